"""A full MetaWorld episode planned by a language model: task text → HTTP → program → success.

The model is the scripted local server (tests/llm/server.py) answering like a chat model — a
short explanation and the program in a Markdown block — and the request goes through the real
``openai`` client. The episode is then replayed offline from the cache with the server stopped.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from geomanip.commands.planner_args import add_planner_arguments, planner_from_args
from geomanip.errors import LLMError
from geomanip.execution.episode import EpisodeConfig
from geomanip.llm.images import decode_data_url
from geomanip.planning.library import load_program
from geomanip.planning.planner import (
    TASK_TEXT,
    LLMTaskPlanner,
    first_observation,
    plan_episode,
    run_planned_episode,
)
from geomanip.program.text import parse_program
from tests.llm.server import ScriptedServer, config_for

pytestmark = pytest.mark.timeout(120)

TASK = "button-press-topdown"

# A model-style answer in our own words: a sentence of reasoning, the program in a fenced
# block, a closing remark. Stage names and the hover height differ from the library's program,
# so the episode provably runs the model's program.
MODEL_ANSWER = """The red button sits on a box in front of the robot and must be pushed straight \
down. Closing the fingers first gives a flat tip to push with; then the gripper hovers over the \
button and presses down through it.

```
- "press the red button from the top down":
  - "make a fist" stage: (stage 1)
    - <"grasp", "">
  - "hover over the red button" stage: (stage 2)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the button of the red button", "the center of the gripper of the robot is directly above the center of the button of the red button by 8 centimeters">
  - "push the button in" stage: (stage 3)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the button of the red button", "the center of the gripper of the robot is directly below the center of the button of the red button by 10 centimeters">
```

The last stage pushes past the button's top so that it is pressed all the way.
"""

PROGRAM_BLOCK = MODEL_ANSWER.split("```")[1]


def _user_parts(request: dict) -> list[dict]:
    users = [m for m in request["messages"] if m["role"] == "user"]
    assert len(users) == 1
    content = users[0]["content"]
    assert isinstance(content, list), "the planner must send an image with the task"
    return content


def test_llm_planned_episode_succeeds_and_replays_offline(tmp_path: Path) -> None:
    config = EpisodeConfig(task=TASK, seed=1, camera="corner")
    cache = tmp_path / "cache"
    server = ScriptedServer().start()
    try:
        server.push(MODEL_ANSWER)
        llm = config_for(server, cache)
        planner = LLMTaskPlanner(llm, run_dir=tmp_path / "run")
        result = run_planned_episode(planner, config)
        requests = list(server.requests)
    finally:
        server.stop()

    # The episode ran the model's program and solved the task.
    assert result.success, result.trace_message
    assert result.program_source == "llm"
    doc = result.to_json()
    assert doc["program"]["source"] == "llm"
    expected = parse_program(PROGRAM_BLOCK)
    recorded = parse_program(doc["program"]["text"])
    assert [s.name for s in recorded.stages] == [s.name for s in expected.stages]
    assert recorded.stages == expected.stages
    library = load_program("metaworld", TASK).program
    assert [s.name for s in recorded.stages] != [s.name for s in library.stages]
    assert (tmp_path / "run" / "plan_001").is_dir()

    # Exactly one question per episode, carrying the task text and the upright camera image.
    assert len(requests) == 1
    assert requests[0]["model"] == "test-model"
    parts = _user_parts(requests[0])
    texts = [p["text"] for p in parts if p["type"] == "text"]
    assert any(TASK_TEXT[TASK] in t for t in texts)
    images = [decode_data_url(p["image_url"]["url"]) for p in parts if p["type"] == "image_url"]
    assert len(images) == 1
    obs = first_observation(config)
    width, height = config.image_size
    assert images[0].shape == (height, width, 3)
    # corner is mounted upside down: the model sees the image turned by π, not the raw one.
    np.testing.assert_array_equal(images[0], np.rot90(obs.rgb, 2))
    assert not np.array_equal(images[0], obs.rgb)

    # Replay: the server is gone, the answer comes from the cache, the program is the same.
    assert not server.running
    parser = argparse.ArgumentParser()
    add_planner_arguments(parser)
    args = parser.parse_args(["--planner", "llm", "--model", "test-model", "--api-key-env", "",
                              "--replay", "--cache-dir", str(cache)])
    replayer = planner_from_args(args, tmp_path / "replay")
    assert isinstance(replayer, LLMTaskPlanner)
    replayed = plan_episode(replayer, config)
    assert replayed.source == "llm"
    assert replayed.program.stages == expected.stages
    assert replayed.text == doc["program"]["text"]
    again = run_planned_episode(replayer, config)
    assert again.success
    assert again.program_text == result.program_text

    # The image is part of the request: another layout is not in the cache.
    with pytest.raises(LLMError):
        plan_episode(replayer, EpisodeConfig(task=TASK, seed=2, camera="corner"))
