"""``geomanip plan`` against the local scripted server, then replayed offline."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from geomanip.cli import main
from geomanip.program.text import parse_program
from tests.llm.server import ScriptedServer

ANSWER = """Here is the plan.
- "close the gripper" stage: (stage 1)
  - <"grasp", "">
- "press the button" stage: (stage 2)
  - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the surface of the button", "the center of the gripper of the robot reaches the center of the surface of the button">
"""


def test_plan_prints_program_and_replays(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image_path = tmp_path / "scene.png"
    rgb = np.zeros((10, 12, 3), np.uint8)
    rgb[..., 0] = 200  # red in RGB
    cv2.imwrite(str(image_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cache = tmp_path / "cache"
    with ScriptedServer() as server:
        server.push(ANSWER)
        argv = ["plan", "press the button", "--image", str(image_path), "--endpoint",
                server.base_url, "--model", "m", "--api-key-env", "", "--cache-dir", str(cache),
                "--run-dir", str(tmp_path / "run")]
        assert main(argv) == 0
        sent = server.requests[0]["messages"][1]["content"][1]["image_url"]["url"]
    online = capsys.readouterr().out
    program = parse_program(online)
    assert program.task == "press the button"
    assert len(program.stages) == 2
    assert (tmp_path / "run" / "plan_001" / "plan_attempt_1.json").exists()
    from geomanip.llm.images import decode_data_url

    assert (decode_data_url(sent)[..., 0] == 200).all()  # sent as RGB, not BGR

    # server gone: replay prints the same program
    replay = ["plan", "press the button", "--image", str(image_path), "--model", "m",
              "--cache-dir", str(cache), "--replay", "--run-dir", str(tmp_path / "run2")]
    assert main(replay) == 0
    assert capsys.readouterr().out == online

    # the JSON form of the same replayed answer reads back as the same program
    from geomanip.program.jsonform import from_json_text

    assert main([*replay, "--json"]) == 0
    assert from_json_text(capsys.readouterr().out) == program
    assert main([*replay, "--raw"]) == 0
    assert capsys.readouterr().out == ANSWER + "\n"


def test_plan_errors_are_clear(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A replay miss and a missing image exit 2 with the reason on stderr."""
    assert main(["plan", "press the button", "--replay", "--cache-dir", str(tmp_path)]) == 2
    assert "no cached answer" in capsys.readouterr().err
    assert main(["plan", "x", "--image", str(tmp_path / "none.png"), "--replay"]) == 2
    assert "not a readable image" in capsys.readouterr().err
