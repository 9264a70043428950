"""Cost code in a real episode: the model's program holds a description the typed compiler
cannot read; in auto mode the planner accepts it and the same endpoint then writes the cost
code for it, which runs in the sandbox and drives a real MetaWorld episode to success.

Everything is real: MuJoCo, the sandbox worker, the ``openai`` client over HTTP to the scripted
local server (tests/llm/server.py).
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

import numpy as np
import pytest

from geomanip.commands.planner_args import (
    add_planner_arguments,
    planner_from_args,
    planner_spec_from_args,
)
from geomanip.errors import ConfigError, RelationError
from geomanip.execution.code_compile import CodeEpisodeResult, episode_takes_compile_fn
from geomanip.execution.episode import EpisodeConfig
from geomanip.planning.llm_planner import check_relations
from geomanip.planning.planner import LLMTaskPlanner, PlannerSpec, run_planned_episode
from geomanip.program.text import parse_program
from tests.llm.server import ScriptedServer, config_for

pytestmark = pytest.mark.timeout(60)

TASK = "button-press-topdown"
HOVER = ("the center of the gripper of the robot sits on the vertical line through the center of "
         "the button of the red button, 8 cm higher")

PROGRAM_ANSWER = f"""Close the fingers, hover over the button, then push down through it.

```
- "press the red button from the top down":
  - "make a fist" stage: (stage 1)
    - <"grasp", "">
  - "line up over the button" stage: (stage 2)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the button of the red button", "{HOVER}">
  - "push the button in" stage: (stage 3)
    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the button of the red button", "the center of the gripper of the robot is directly below the center of the button of the red button by 10 centimeters">
```
"""

REPAIRED_ANSWER = PROGRAM_ANSWER.replace(
    HOVER, "the center of the gripper of the robot is directly above the center of the button of "
           "the red button by 8 centimeters")

COST_CODE = '''The gripper's centre must be on the button's vertical axis, 8 cm above its centre.

```python
def stage_2_subgoal_constraint1():
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    b = get_point_cloud("the button of the red button", -1).mean(axis=0)
    return float(np.linalg.norm(g[:2] - b[:2]) + abs(g[2] - b[2] - 0.08))
```
'''

needs_hookup = pytest.mark.skipif(
    not episode_takes_compile_fn(),
    reason="run_metaworld_episode needs compile_fn: StageExecutor(..., compile_fn=compile_fn)",
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    add_planner_arguments(p)
    return p


def test_the_hover_description_is_rejected_by_the_typed_check() -> None:
    with pytest.raises(RelationError, match="no relation keyword"):
        check_relations(parse_program(PROGRAM_ANSWER.split("```")[1]))


def test_typed_mode_repairs_auto_mode_accepts(tmp_path: Path) -> None:
    with ScriptedServer() as server:
        server.push(PROGRAM_ANSWER, REPAIRED_ANSWER)
        typed = LLMTaskPlanner(config_for(server, tmp_path / "c1"))
        planned = typed.plan("press the red button from the top down", None)
        assert planned.attempts == 2  # sent back for repair, as before
        assert "no relation keyword" in server.requests[1]["messages"][-1]["content"]
        assert HOVER not in planned.text

        server.push(PROGRAM_ANSWER)
        auto = LLMTaskPlanner(config_for(server, tmp_path / "c2"), cost_mode="auto")
        planned = auto.plan("press the red button from the top down", None)
        assert planned.attempts == 1 and HOVER in planned.text
        assert len(server.requests) == 3


def test_cost_mode_flag() -> None:
    p = _parser()
    base = ["--planner", "llm", "--endpoint", "http://127.0.0.1:9/v1", "--model", "m"]
    assert planner_spec_from_args(p.parse_args(base)).cost_mode == "typed"
    spec = planner_spec_from_args(p.parse_args([*base, "--cost-mode", "auto"]))
    assert spec.cost_mode == "auto" and spec.to_json()["cost_mode"] == "auto"
    assert pickle.loads(pickle.dumps(spec)) == spec
    assert "cost_mode" not in planner_spec_from_args(p.parse_args(base)).to_json()
    with pytest.raises(ConfigError, match="--cost-mode code .*needs --planner llm"):
        planner_spec_from_args(p.parse_args(["--cost-mode", "code"]))
    assert planner_spec_from_args(p.parse_args(["--cost-mode", "typed"])).name == "library"
    with pytest.raises(SystemExit):
        p.parse_args([*base, "--cost-mode", "sometimes"])
    with pytest.raises(ConfigError, match="valid modes: typed, auto, code"):
        PlannerSpec("llm", config_for(ScriptedServer(), Path("/nonexistent")), cost_mode="x")
    with pytest.raises(ConfigError, match="needs the llm planner"):
        PlannerSpec("library", cost_mode="auto")


@needs_hookup
def test_auto_mode_episode_runs_the_rejected_constraint_as_code(tmp_path: Path) -> None:
    config = EpisodeConfig(task=TASK, seed=1, camera="corner")
    with ScriptedServer() as server:
        server.push(PROGRAM_ANSWER, COST_CODE)
        planner = LLMTaskPlanner(config_for(server, tmp_path / "cache"), run_dir=tmp_path / "run",
                                 cost_mode="auto")
        result = run_planned_episode(planner, config)
        requests = list(server.requests)

    assert isinstance(result, CodeEpisodeResult)
    assert result.success, result.trace_message
    assert HOVER in result.program_text

    # One program question, then one cost-code question naming the function, with the image.
    assert len(requests) == 2
    user = [m for m in requests[1]["messages"] if m["role"] == "user"][0]["content"]
    assert [p["type"] for p in user] == ["text", "image_url"]
    assert "`stage_2_subgoal_constraint1()`" in user[0]["text"] and HOVER in user[0]["text"]
    assert (tmp_path / "run" / "plan_001").is_dir() and (tmp_path / "run" / "cost_code_001").is_dir()

    # The record says which constraint ran as code, and why.
    doc = result.to_json()
    (code,) = doc["cost_code"]["constraints"]
    assert doc["cost_code"]["mode"] == "auto"
    assert (code["stage"], code["function"], code["description"]) == (
        2, "stage_2_subgoal_constraint1", HOVER)
    assert "no relation keyword" in code["reason"] and code["answers"] == 1
    assert result.bench_row()["code_constraints"] == ["stage_2_subgoal_constraint1"]

    # Stage 2 was solved with the code term: its goal is 8 cm over where stage 3 pushed.
    hover = [s for s in doc["stages"] if s["stage"] == 2][-1]
    press = [s for s in doc["stages"] if s["stage"] == 3][-1]
    assert hover["ok"] and hover["solves"][-1]["satisfied"]
    assert HOVER in hover["solves"][-1]["costs"]
    goal2 = np.array(hover["solves"][-1]["goal_m"])
    goal3 = np.array(press["solves"][-1]["goal_m"])  # typed: 10 cm below the button's centre
    np.testing.assert_allclose(goal2[:2], goal3[:2], atol=0.02)
    assert goal2[2] - goal3[2] == pytest.approx(0.18, abs=0.02)

    # Replay: the server is gone; the program and the cost code come from the cache.
    args = _parser().parse_args(["--planner", "llm", "--model", "test-model", "--api-key-env", "",
                                 "--replay", "--cache-dir", str(tmp_path / "cache"),
                                 "--cost-mode", "auto"])
    replayer = planner_from_args(args, tmp_path / "replay")
    assert isinstance(replayer, LLMTaskPlanner) and replayer.cost_mode == "auto"
    again = run_planned_episode(replayer, config)
    assert isinstance(again, CodeEpisodeResult) and again.success
    assert again.to_json()["cost_code"]["constraints"][0]["function"] == code["function"]


@needs_hookup
def test_run_command_with_cost_mode_auto_records_the_code(tmp_path: Path) -> None:
    import json

    from geomanip.cli import main

    out = tmp_path / "episode"
    with ScriptedServer() as server:
        server.push(PROGRAM_ANSWER, COST_CODE)
        status = main(["run", f"metaworld:{TASK}", "--seed", "1", "--camera", "corner",
                       "--out", str(out), "--planner", "llm", "--cost-mode", "auto",
                       "--endpoint", server.base_url, "--model", "scripted-vlm",
                       "--api-key-env", "", "--cache-dir", str(tmp_path / "cache")])
        assert len(server.requests) == 2
    assert status == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["success"] is True
    assert [c["function"] for c in doc["cost_code"]["constraints"]] == ["stage_2_subgoal_constraint1"]
    assert (out / "llm" / "cost_code_001").is_dir()
