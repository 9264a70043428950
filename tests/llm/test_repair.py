"""The repair loop: errors go back to the model; attempts are bounded and recorded."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geomanip.errors import LLMError
from geomanip.llm.answers import MaskChoice, parse_mask_choice
from geomanip.llm.client import LLMClient
from geomanip.llm.config import LLMConfig
from geomanip.llm.images import image_part, text_part
from geomanip.llm.repair import FOLLOW_UP, ask_until_valid
from tests.llm.server import ScriptedServer

QUESTION = [{"role": "user", "content": [text_part("which?"), image_part(np.zeros((4, 4, 3), np.uint8))]}]


def _choice(text: str) -> MaskChoice:
    return parse_mask_choice(text, n_candidates=3)


def test_malformed_answer_repaired_on_second_try(
    llm_server: ScriptedServer, llm_config: LLMConfig, tmp_path: Path
) -> None:
    """The second request carries the bad answer and a follow-up naming the error."""
    llm_server.push("I think it is the handle.", "image 1, left edge")
    run = tmp_path / "run"
    result = ask_until_valid(LLMClient(llm_config), QUESTION, _choice, run_dir=run, label="mask")
    assert result.value == MaskChoice(1, "left edge")
    assert [a.error is None for a in result.attempts] == [False, True]
    second = llm_server.requests[1]["messages"]
    assert len(second) == 3
    assert second[1] == {"role": "assistant", "content": "I think it is the handle."}
    follow = second[2]["content"]
    assert follow.startswith("Your answer could not be used: ")
    assert "image <i>, <geometry>" in follow
    assert follow.endswith("Please answer again following the format.")
    files = sorted(p.name for p in run.iterdir())
    assert files == ["mask_attempt_1.json", "mask_attempt_2.json"]
    rec = json.loads((run / "mask_attempt_1.json").read_text())
    assert rec["answer"] == "I think it is the handle."
    assert rec["error"] == result.attempts[0].error
    url = rec["messages"][0]["content"][1]["image_url"]["url"]
    assert url.startswith("<data url,") and "sha256" in url  # the image is not copied


def test_attempts_are_bounded(llm_server: ScriptedServer, llm_config: LLMConfig, tmp_path: Path) -> None:
    """After max_attempts refusals: an LLMError with the last error; no further request."""
    llm_server.push("no", "still no", "nope", "image 0, area")
    with pytest.raises(LLMError, match=r"after 3 attempt\(s\).*image <i>") as info:
        ask_until_valid(LLMClient(llm_config), QUESTION, _choice, max_attempts=3, run_dir=tmp_path)
    assert str(tmp_path) in str(info.value)
    assert len(llm_server.requests) == 3
    assert llm_server.pending == 1
    # the conversation grows by two turns per refusal
    assert [len(r["messages"]) for r in llm_server.requests] == [1, 3, 5]


def test_default_attempts_come_from_config(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    llm_server.push("x", "y")
    with pytest.raises(LLMError):
        ask_until_valid(LLMClient(llm_config.replace(repair_attempts=2)), QUESTION, _choice)
    assert len(llm_server.requests) == 2


def test_first_good_answer_is_taken(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    llm_server.push("image 2, center", "image 0, area")
    result = ask_until_valid(LLMClient(llm_config), QUESTION, _choice)
    assert result.value.index == 2 and len(result.attempts) == 1


def test_repaired_run_replays_identically(
    llm_server: ScriptedServer, llm_config: LLMConfig, tmp_path: Path
) -> None:
    """A replay of a repaired run makes the same attempts with the same answers, offline."""
    llm_server.push("garbage", "image 2, right edge")
    online = ask_until_valid(LLMClient(llm_config), QUESTION, _choice)
    llm_server.stop()
    offline = ask_until_valid(LLMClient(llm_config.replace(replay=True)), QUESTION, _choice)
    assert offline.value == online.value
    assert [a.answer for a in offline.attempts] == [a.answer for a in online.attempts]
    assert [a.key for a in offline.attempts] == [a.key for a in online.attempts]


def test_follow_up_wording() -> None:
    assert FOLLOW_UP.format(error="E") == (
        "Your answer could not be used: E. Please answer again following the format."
    )
