"""Revisions by the language model, over real HTTP: the real openai client
(:class:`~geomanip.llm.client.LLMClient`) talks to a local scripted
:class:`~geomanip.bench.answer_server.AnswerServer`; the tests check what was sent and what
the revision holds."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from geomanip.agent.diff import format_diff
from geomanip.agent.revise import Reviser, is_long_horizon, load_revise_prompt, sentences
from geomanip.bench.answer_server import AnswerServer
from geomanip.errors import LLMError
from geomanip.execution.flow import RepeatN, program_flows
from geomanip.llm.client import LLMClient
from geomanip.llm.config import LLMConfig
from geomanip.perception.selection import LabelSelector
from geomanip.program.text import parse_program

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
BASKETBALL = (ROOT / "programs" / "metaworld" / "basketball.txt").read_text()
BY_5 = "directly above the center of the rim of the hoop by 5 cm"
CURRENT = BASKETBALL.replace(BY_5, BY_5.replace("5 cm", "20 cm"))
REVISED = BASKETBALL.replace(BY_5, BY_5.replace("5 cm", "10 cm"))
MESSAGE = "The height is too large."

MULTI = """Here is the program.

- "pick up the basketball, raise and lower it three times, then put it into the hoop":
  - "grasp the basketball" stage: (stage 1)
    - <"grasp", "the body of the basketball">
  - "raise the basketball" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the body of the basketball is above its initial position by 15 cm">
  - "lower the basketball" stage: (stage 3)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the body of the basketball is below its initial position by 10 cm">
    - <"flow constraints", "repeat stages 2 to 3 for 3 times">
  - "move the basketball over the hoop" stage: (stage 4)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball is directly above the center of the rim of the hoop by 5 cm">
  - "release the basketball" stage: (stage 5)
    - <"release">
"""


def _image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (12, 16, 3), dtype=np.uint8)


@pytest.fixture
def serve(tmp_path: Path) -> Iterator[Any]:
    servers: list[AnswerServer] = []

    def start(answers: str | Sequence[str], attempts: int = 3,
              run_dir: Path | None = None) -> tuple[Reviser, AnswerServer]:
        server = AnswerServer({"scripted": answers}).start()
        servers.append(server)
        config = LLMConfig(base_url=server.base_url, model="scripted", api_key_env="",
                           cache_dir=tmp_path / "cache", repair_attempts=attempts,
                           max_retries=0, timeout_s=10)
        return Reviser(LLMClient(config), run_dir), server

    yield start
    for s in servers:
        s.stop()


def _texts(body: dict[str, Any]) -> str:
    out = []
    for m in body["messages"]:
        c = m["content"]
        out.extend([c] if isinstance(c, str) else [p.get("text", "") for p in c])
    return "\n".join(out)


def _images(body: dict[str, Any]) -> int:
    return sum(1 for m in body["messages"] if isinstance(m["content"], list)
               for p in m["content"] if p.get("type") == "image_url")


def test_chat_the_height_is_too_large(serve: Any) -> None:
    reviser, server = serve("Lowered it.\n\n```\n" + REVISED + "```\n")
    rev = reviser.chat(MESSAGE, CURRENT, _image())
    assert rev.source == "chat" and rev.request == MESSAGE
    assert rev.program == parse_program(REVISED)
    assert rev.text and parse_program(rev.text) == rev.program
    (ch,) = rev.diff.changes
    assert (ch.stage, ch.change, ch.what) == (3, "changed", "sub-goal")
    assert ch.old.endswith("by 20 cm") and ch.new.endswith("by 10 cm")
    assert rev.diff.changed_stages == (3,)
    assert "by 10 cm" in format_diff(rev.diff)
    (body,) = server.bodies["scripted"]
    sent = _texts(body)
    assert CURRENT.strip() in sent and MESSAGE in sent
    assert load_revise_prompt("revise_rules").strip() in sent
    assert _images(body) == 1
    assert rev.answer.startswith("Lowered it.")
    assert rev.attempts == ("attempt 1: accepted",)


def test_a_malformed_first_answer_is_repaired_by_the_second(serve: Any, tmp_path: Path) -> None:
    reviser, server = serve(["I would lower the ball a little.", REVISED],
                            run_dir=tmp_path / "run")
    rev = reviser.chat(MESSAGE, CURRENT, None)
    assert server.requests == {"scripted": 2}
    assert rev.program == parse_program(REVISED) and len(rev.diff.changes) == 1
    first, second = server.bodies["scripted"]
    assert second["messages"][:2] == first["messages"]
    assert second["messages"][2] == {"role": "assistant",
                                     "content": "I would lower the ball a little."}
    assert "could not be used" in second["messages"][3]["content"]
    assert len(rev.attempts) == 2
    records = [json.loads(Path(p).read_text()) for p in rev.attempts]
    assert records[0]["error"] and records[1]["error"] is None
    assert all(str(tmp_path / "run" / "chat_001") in p for p in rev.attempts)


def test_an_unreadable_constraint_is_refused_and_every_answer_bad_is_an_error(serve: Any) -> None:
    bad = REVISED.replace(BY_5.replace("5 cm", "10 cm"), "wobbles near the rim of the hoop")
    reviser, server = serve([bad], attempts=2)
    with pytest.raises(LLMError, match="no usable chat after 2"):
        reviser.chat(MESSAGE, CURRENT, None)
    assert server.requests == {"scripted": 2}
    assert "wobbles" in server.bodies["scripted"][1]["messages"][3]["content"]


def test_a_scene_refuses_a_part_it_does_not_have(serve: Any) -> None:
    banana = REVISED.replace('"grasp", "the body of the basketball"', '"grasp", "the body of the banana"')
    reviser, server = serve([banana, REVISED])
    rev = reviser.chat(MESSAGE, CURRENT, None, scene=LabelSelector.for_metaworld("basketball"))
    assert server.requests == {"scripted": 2} and rev.program == parse_program(REVISED)
    assert "banana" in server.bodies["scripted"][1]["messages"][3]["content"]


def test_from_failure_sends_the_record_the_frames_and_the_question(serve: Any) -> None:
    record = json.loads((DATA / "basketball_slipped.json").read_text())
    near = ('    - <"sub-goal constraints", "the center of the gripper of the robot", "the center '
            'of the body of the basketball", "the center of the gripper of the robot is within 2 '
            'cm of the center of the body of the basketball">\n')
    key = '<"grasp", "the body of the basketball">\n'
    fixed = BASKETBALL.replace(key, key + near)
    reviser, server = serve(fixed)
    question = "The basketball slips. Why?"
    frames = [_image(k) for k in range(9)]
    rev = reviser.from_failure(question, BASKETBALL, record, frames)
    assert rev.source == "failure" and rev.request == question
    assert [(c.stage, c.change, c.what) for c in rev.diff.changes] == [(1, "added", "sub-goal")]
    (body,) = server.bodies["scripted"]
    sent = _texts(body)
    assert BASKETBALL.strip() in sent and question.replace('"', "'") in sent
    assert "slipped out of the gripper" in sent  # the record's own words
    assert "names the failure: slipped" in sent  # the offline analyser's reading
    assert "stage 3 (move, 'move the basketball over the hoop'): FAILED" in sent
    assert _images(body) == 4


def test_from_demo_sends_the_frames_and_the_request(serve: Any) -> None:
    reviser, server = serve(REVISED)
    frames = np.stack([_image(k) for k in range(20)])
    rev = reviser.from_demo("Follow the demonstration.", CURRENT, list(frames))
    assert rev.source == "demo" and len(rev.diff.changes) == 1
    (body,) = server.bodies["scripted"]
    sent = _texts(body)
    assert "Follow the demonstration." in sent and CURRENT.strip() in sent
    assert _images(body) == reviser.config.video_frames


def test_a_command_of_several_sentences_becomes_one_program_with_flow(serve: Any) -> None:
    command = ("Pick up the basketball. Raise and lower it three times. "
               "Then put it into the hoop.")
    assert is_long_horizon(command) and len(sentences(command)) == 3
    reviser, server = serve(MULTI)
    rev = reviser.plan(command, _image(), scene=LabelSelector.for_metaworld("basketball"))
    assert rev.source == "plan" and len(rev.program.stages) == 5
    flows = program_flows(rev.program)
    assert any(isinstance(f, RepeatN) and f.count == 3 for f in flows)
    assert rev.diff.changed_stages == (1, 2, 3, 4, 5)
    (body,) = server.bodies["scripted"]
    sent = _texts(body)
    assert load_revise_prompt("revise_long_horizon").strip() in sent and command in sent
    assert _images(body) == 1


def test_a_one_sentence_command_gets_no_long_horizon_rules(serve: Any) -> None:
    reviser, server = serve(BASKETBALL)
    rev = reviser.plan("Put the basketball into the hoop.", None)
    assert rev.program == parse_program(BASKETBALL)
    assert "several sentences" not in _texts(server.bodies["scripted"][0])
    assert not is_long_horizon("Put the basketball into the hoop.")
