"""The LLM planner end to end: real openai client, HTTP, the scripted local server."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.errors import ConfigError, LLMError
from geomanip.llm.client import LLMClient
from geomanip.llm.config import LLMConfig
from geomanip.llm.images import decode_data_url
from geomanip.planning import prompts
from geomanip.planning.llm_planner import LLMPlanner, PlanResult
from geomanip.program.ir import GeometricRef, PartRef, StageKind
from tests.llm.server import ScriptedServer, config_for

TASK = "put the basketball into the hoop"

TEXT_ANSWER = """The ball must be grasped, lifted, carried over the hoop and dropped.

```
- "grasp the basketball" stage: (stage 1)
  - <"grasp", "the body of the basketball">
  - <"sub-goal constraints", "the heading direction of the gripper approach of the robot", "the normal of the surface of the table", "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table">
- "lift the ball" stage: (stage 2)
  - <"sub-goal constraints", "the center of the body of the basketball", "the area of the surface of the table", "the center of the body of the basketball is above the area of the surface of the table by 20 centimeters">
- "move over the hoop" stage: (stage 3)
  - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball is directly above the center of the rim of the hoop by 10 centimeters">
- "drop the ball" stage: (stage 4)
  - <"release">
```

This should put the ball through the hoop.
"""

BROKEN_ANSWER = """- "grasp the basketball" stage: (stage 1)
  - <"grasp", "the body of the basketball"
"""

UNSUPPORTED_RELATION = """- "hover" stage: (stage 1)
  - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball dances happily near the center of the rim of the hoop">
"""


@pytest.fixture
def llm_server() -> Iterator[ScriptedServer]:
    """A started scripted server, stopped after the test."""
    with ScriptedServer() as server:
        yield server


@pytest.fixture
def llm_config(llm_server: ScriptedServer, tmp_path: Path) -> LLMConfig:
    return config_for(llm_server, tmp_path / "cache")


def _image() -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.integers(0, 256, size=(24, 32, 3), dtype=np.uint8)


def _planner(cfg: LLMConfig, run: Path | None = None, **kw: object) -> LLMPlanner:
    return LLMPlanner(LLMClient(cfg), run_dir=run, **kw)  # type: ignore[arg-type]


def test_decomposition_text_answer(llm_server: ScriptedServer, llm_config: LLMConfig, tmp_path: Path) -> None:
    """A Markdown-wrapped text-format answer becomes the TaskProgram it describes."""
    llm_server.push(TEXT_ANSWER)
    result = _planner(llm_config, tmp_path / "run").plan(TASK, _image())
    assert isinstance(result, PlanResult) and result.source == "llm"
    prog = result.program
    assert prog.task == TASK
    assert [s.kind for s in prog.stages] == [StageKind.GRASP, StageKind.MOVE, StageKind.MOVE, StageKind.RELEASE]
    assert prog.stages[0].grasp_target == PartRef("body", "basketball")
    over = prog.stages[2].subgoals[0]
    assert over.refs == (GeometricRef("center", "body", "basketball"), GeometricRef("center", "rim", "hoop"))
    assert len(result.attempts) == 1 and result.answer == TEXT_ANSWER
    assert (tmp_path / "run" / "plan_001" / "plan_attempt_1.json").exists()


def test_request_carries_task_rules_and_image(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """System turn = rules + examples; user turn = the task and the image as a PNG data URL."""
    llm_server.push(TEXT_ANSWER)
    image = _image()
    _planner(llm_config).plan(TASK, image)
    system, user = llm_server.requests[0]["messages"]
    assert system["role"] == "system"
    assert "sub-goal constraints" in system["content"] and "flow constraints" in system["content"]
    assert "Worked examples" in system["content"]
    text, picture = user["content"]
    assert TASK in text["text"]
    np.testing.assert_array_equal(decode_data_url(picture["image_url"]["url"]), image)


def test_video_goes_as_sampled_frames(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    frames = np.stack([np.full((8, 8, 3), i, np.uint8) for i in range(30)])
    llm_server.push(TEXT_ANSWER)
    _planner(llm_config.replace(video_frames=4)).plan(TASK, video=frames)
    parts = llm_server.requests[0]["messages"][1]["content"]
    urls = [p["image_url"]["url"] for p in parts if p["type"] == "image_url"]
    assert [int(decode_data_url(u)[0, 0, 0]) for u in urls] == [0, 10, 19, 29]


def test_malformed_program_repaired(llm_server: ScriptedServer, llm_config: LLMConfig, tmp_path: Path) -> None:
    """A parse error goes back with its position; the second answer is accepted."""
    llm_server.push(BROKEN_ANSWER, TEXT_ANSWER)
    result = _planner(llm_config, tmp_path).plan(TASK, _image())
    assert len(result.attempts) == 2
    first_error = result.attempts[0].error
    assert first_error is not None and "line 2" in first_error
    follow = llm_server.requests[1]["messages"][-1]["content"]
    assert follow == f"Your answer could not be used: {first_error.rstrip('. ')}. Please answer again following the format."
    assert len(result.program.stages) == 4


def test_unsupported_relation_goes_back(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """A description no relation reads is refused by the default check and repaired."""
    pytest.importorskip("geomanip.constraints.relations")
    llm_server.push(UNSUPPORTED_RELATION, TEXT_ANSWER)
    result = _planner(llm_config).plan(TASK)
    assert "dances happily" in (result.attempts[0].error or "")
    assert len(result.attempts) == 2


def test_gives_up_after_attempts(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    llm_server.push(BROKEN_ANSWER, BROKEN_ANSWER)
    with pytest.raises(LLMError, match=r"no usable plan after 2 attempt"):
        _planner(llm_config.replace(repair_attempts=2)).plan(TASK)


def test_plan_replays_offline(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """With the server stopped, replay gives the same attempts and the same program."""
    llm_server.push(BROKEN_ANSWER, TEXT_ANSWER)
    online = _planner(llm_config).plan(TASK, _image())
    llm_server.stop()
    offline = _planner(llm_config.replace(replay=True)).plan(TASK, _image())
    assert offline.program == online.program
    assert [a.answer for a in offline.attempts] == [a.answer for a in online.attempts]


COST_CODE_ANSWER = '''Here are the cost functions.

```python
### <stage constraints splitter> ###
### stage 1 sub-goal constraints
def stage_1_subgoal_constraint1():
    """constraints: <"grasp", "the body of the basketball">"""
    return grasp("the body of the basketball")

### <stage constraints splitter> ###
### stage 3 sub-goal constraints
def stage_3_subgoal_constraint1():
    """constraints: <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "... directly above ... by 10 centimeters">"""
    ball = get_point_cloud("the body of the basketball", -1).mean(axis=0)
    rim = get_point_cloud("the rim of the hoop", -1).mean(axis=0)
    return float(np.linalg.norm(ball[:2] - rim[:2]) + abs(ball[2] - rim[2] - 0.10))

object_to_segment = ["the body of the basketball", "the center of the rim of the hoop"]
```
'''


def test_cost_code_mode(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The answer's Python is extracted (not run) with its cost functions listed."""
    llm_server.push("no code here", COST_CODE_ANSWER)
    result = _planner(llm_config).cost_code(TASK, "- \"s\" stage: (stage 1)\n  - <\"release\">")
    assert result.code.functions == ("stage_1_subgoal_constraint1", "stage_3_subgoal_constraint1")
    assert "object_to_segment" in result.code.assignments
    assert "Here are" not in result.code.source
    assert len(result.attempts) == 2
    prompt = llm_server.requests[0]["messages"][1]["content"]
    assert "get_point_cloud" in prompt and "<stage constraints splitter>" in prompt


def test_cost_code_with_import_is_refused(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The sandbox's static check refuses imports; the refusal goes back to the model."""
    pytest.importorskip("geomanip.sandbox.check")
    bad = "```python\nimport os\ndef stage_1_path_constraint1():\n    return 0.0\n```"
    llm_server.push(bad, COST_CODE_ANSWER)
    result = _planner(llm_config).cost_code(TASK, "...")
    assert "import" in (result.attempts[0].error or "")
    assert len(result.attempts) == 2


def test_mask_selection(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """Pairs go as (tinted scene, white mask) labelled image i; 'image 2, left edge' is read."""
    image = _image()
    masks = [np.zeros(image.shape[:2], bool) for _ in range(3)]
    for i, m in enumerate(masks):
        m[2 * i:2 * i + 5, 3:9] = True
    llm_server.push("image 7, area", "Image 0 is the frame; image 2 is the door.\nimage 2, left edge")
    result = _planner(llm_config).select_mask("door", "cabinet", image, masks)
    assert (result.choice.index, result.choice.geometry) == (2, "left edge")
    assert "image 0 .. image 2" in (result.attempts[0].error or "")
    parts = llm_server.requests[0]["messages"][0]["content"]
    labels = [p["text"] for p in parts if p["type"] == "text"][1:]
    assert labels == ["image 0:", "image 1:", "image 2:"]
    shown = [decode_data_url(p["image_url"]["url"]) for p in parts if p["type"] == "image_url"]
    assert len(shown) == 6
    np.testing.assert_array_equal(shown[5] > 0, masks[2])  # the white mask of pair 2


def test_mask_code(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    answer = "```python\ndef segment_object(mask):\n    out = np.zeros_like(mask)\n    out[:, :2] = mask[:, :2]\n    return out\n```"
    llm_server.push("def other(mask):\n    return mask\n", answer)
    result = _planner(llm_config).mask_code("hinge", "door", 2, "left edge", np.ones((4, 4), bool))
    assert result.code.functions == ("segment_object",)
    assert "segment_object()" in (result.attempts[0].error or "")
    text = llm_server.requests[0]["messages"][1]["content"][0]["text"]
    assert "image 2" in text and "the hinge of the door" in text and "left edge" in text


# -- prompts ---------------------------------------------------------------------------


def test_every_prompt_loads_and_slots_are_known() -> None:
    expected = {
        "plan_query": {"task"}, "plan_json": {"schema"}, "code_rules": {"task", "program"},
        "mask_select": {"count", "object", "part"},
        "mask_process": {"index", "object", "part", "geometry"},
        "code_request": {"task", "stage", "functions", "parts", "moving"},
    }
    for name in prompts.PROMPT_NAMES:
        text = prompts.load_prompt(name)
        assert len(text) > 100
        assert prompts.slots(text) == expected.get(name, set()), name


def test_render_refuses_missing_and_extra() -> None:
    with pytest.raises(ConfigError, match="missing"):
        prompts.render("a {{x}} b")
    with pytest.raises(ConfigError, match="unused"):
        prompts.render("a {{x}}", x="1", y="2")
    assert prompts.render("a {{x}} {{x}}", x="1") == "a 1 1"


def _example_programs() -> list[tuple[str, str]]:
    text = prompts.load_prompt("plan_examples")
    out = []
    for sec in re.split(r"^## ", text, flags=re.M)[1:]:
        title, body = sec.split("\n", 1)
        out.append((title, "\n".join(ln for ln in body.splitlines() if ln.lstrip().startswith("- "))))
    return out


@pytest.mark.parametrize(("title", "program"), _example_programs())
def test_worked_examples_parse_and_are_supported(title: str, program: str) -> None:
    """The prompt teaches only what the parser reads and the relations support."""
    from geomanip.program.text import parse_program

    prog = parse_program(program)
    assert prog.stages, title
    relations = pytest.importorskip("geomanip.constraints.relations")
    for stage in prog.stages:
        for c in stage.constraints:
            relations.parse_relation(c)


def test_answer_format_block_parses() -> None:
    """The answer layout in the rules numbers the stages and shows the release tuple."""
    rules = prompts.load_prompt("plan_rules")
    block = rules.split("```")[-2]
    assert '(stage 1)' in block and '<"release">' in block


def test_structured_system_prompt_embeds_schema() -> None:
    schema = {"type": "object", "properties": {"stages": {"type": "array"}}}
    text = prompts.planner_system_prompt(structured=True, schema=schema)
    assert json.dumps(schema, indent=1) in text
    with pytest.raises(ConfigError):
        prompts.planner_system_prompt(structured=True)


# -- structured output -----------------------------------------------------------------


def _json_answer() -> tuple[str, object]:
    from geomanip.program.jsonform import program_to_json
    from geomanip.program.markdown import extract_program

    program = extract_program(TEXT_ANSWER, task=TASK)
    return json.dumps(program_to_json(program)), program


def test_structured_output_json_answer(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """With structured_output the schema goes as response_format and JSON answers are read."""
    import jsonschema

    answer, expected = _json_answer()
    bad = json.dumps({"task": TASK, "stages": [{"name": "x", "kind": "jump"}]})
    llm_server.push(bad, answer)
    result = _planner(llm_config.replace(structured_output=True)).plan(TASK, _image())
    assert result.program == expected
    assert "$.stages[0]" in (result.attempts[0].error or "")
    fmt = llm_server.requests[0]["response_format"]
    assert fmt["type"] == "json_schema"
    assert fmt["json_schema"]["name"] == "task_program"
    jsonschema.validate(json.loads(answer), fmt["json_schema"]["schema"])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(json.loads(bad), fmt["json_schema"]["schema"])
    assert "JSON" in llm_server.requests[0]["messages"][0]["content"]


def test_structured_answer_in_a_fence(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    answer, expected = _json_answer()
    llm_server.push("not json {", f"```json\n{answer}\n```")
    result = _planner(llm_config.replace(structured_output=True)).plan(TASK)
    assert result.program == expected
    assert "not valid JSON" in (result.attempts[0].error or "")


# -- the extracted code runs in the sandbox (never in this process) ---------------------


def test_cost_code_runs_in_sandbox(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The extracted cost is 0 where the ball is 10 cm directly above the rim, > 0 elsewhere."""
    from geomanip.sandbox.costcode import CostCodeSession
    from geomanip.sandbox.module import CloudData

    llm_server.push(COST_CODE_ANSWER)
    code = _planner(llm_config).cost_code(TASK, "...").code
    rng = np.random.default_rng(0)
    ball0 = np.array([0.1, 0.6, 0.05])
    rim = np.array([0.0, 0.8, 0.3])
    ball = ball0 + rng.normal(scale=0.01, size=(50, 3))
    ball -= ball.mean(axis=0) - ball0
    ring = rim + np.c_[0.1 * np.cos(np.linspace(0, 6.28, 40)), 0.1 * np.sin(np.linspace(0, 6.28, 40)), np.zeros(40)]
    ring -= ring.mean(axis=0) - rim
    clouds = CloudData(
        {"the body of the basketball": {-1: ball}, "the rim of the hoop": {-1: ring}},
        moving=frozenset({"the body of the basketball"}), R0=np.eye(3), t0=ball0,
    )
    with CostCodeSession(code.source, clouds) as session:
        target = np.r_[rim + [0.0, 0.0, 0.10], 0.0, 0.0, 0.0]
        off = np.r_[rim + [0.05, 0.0, 0.10], 0.0, 0.0, 0.0]
        costs = session.evaluate("stage_3_subgoal_constraint1", np.stack([target, off]))
        directive = session.directive("stage_1_subgoal_constraint1")
    assert costs[0] == pytest.approx(0.0, abs=1e-9)
    assert costs[1] == pytest.approx(0.05, abs=1e-9)
    assert directive is not None and directive.kind == "grasp"


def test_mask_code_runs_in_sandbox(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """The extracted segment_object keeps the leftmost pixel of every row of the mask."""
    from geomanip.sandbox.mask import run_mask_function

    answer = (
        "```python\ndef segment_object(mask):\n    out = np.zeros_like(mask)\n"
        "    rows = np.nonzero(mask.any(axis=1))[0]\n    cols = np.argmax(mask, axis=1)\n"
        "    out[rows, cols[rows]] = True\n    return out\n```"
    )
    llm_server.push(answer)
    mask = np.zeros((6, 8), bool)
    mask[1:5, 3:7] = True
    code = _planner(llm_config).mask_code("hinge", "door", 0, "left edge", mask).code
    out = run_mask_function(code.source, mask)
    expected = np.zeros_like(mask)
    expected[1:5, 3] = True
    np.testing.assert_array_equal(out, expected)


UNDECIDABLE_FLOW = TEXT_ANSWER.replace(
    '  - <"release">',
    '  - <"release">\n  - <"flow constraints", "the crowd cheers loudly"> (go to stage 1 if not satisfied)',
)
DECIDABLE_FLOW = TEXT_ANSWER.replace(
    '  - <"grasp", "the body of the basketball">',
    '  - <"grasp", "the body of the basketball">\n'
    '  - <"flow constraints", "if the basketball is grasped, go to stage 2; otherwise retry stage 1">',
)


def test_undecidable_flow_condition_is_refused_at_planning_time(
    llm_server: ScriptedServer, llm_config: LLMConfig
) -> None:
    """With no vision-language model for conditions, a condition no predicate decides goes back
    to the model naming the condition and the supported predicates; a decidable one is taken."""
    llm_server.push(UNDECIDABLE_FLOW, DECIDABLE_FLOW)
    result = _planner(llm_config).plan(TASK)
    error = result.attempts[0].error or ""
    assert "the crowd cheers loudly" in error and "stage 4" in error
    assert "supported predicates" in error and "is grasped" in error
    assert len(result.attempts) == 2
    assert result.program.stages[0].flow is not None


def test_code_modes_check_flows_too() -> None:
    """Every cost mode refuses an undecidable flow condition before the episode."""
    from geomanip.errors import FlowError
    from geomanip.planning.llm_planner import check_for_cost_mode
    from geomanip.program.text import parse_program

    program = parse_program(UNDECIDABLE_FLOW.split("```")[1])
    for mode in ("typed", "auto", "code"):
        check = check_for_cost_mode(mode)
        assert check is not None
        with pytest.raises(FlowError, match="the crowd cheers loudly"):
            check(program)
    check_for_cost_mode("typed")(parse_program(DECIDABLE_FLOW.split("```")[1]))  # type: ignore[misc]


HAMMER_TASK = "hammer the nail into the block with the hammer"
HAMMER_WITH_BLOCK_FLOW = """```
- "grasp the hammer" stage: (stage 1)
  - <"grasp", "the handle of the hammer">
- "lift the hammer" stage: (stage 2)
  - <"sub-goal constraints", "the center of the head of the hammer", "the center of the head of the nail", "the center of the head of the hammer is above the center of the head of the nail by 2 cm">
- "strike the nail" stage: (stage 3)
  - <"sub-goal constraints", "the center of the head of the hammer", "the center of the head of the nail", "the center of the head of the hammer is directly in front of the center of the head of the nail by 2 cm">
  - <"flow constraints", "the nail is hammered into the block"> (go to stage 3 if not satisfied)
```
"""


def test_plan_with_the_scene_accepts_a_condition_on_a_scene_object(
    llm_server: ScriptedServer, llm_config: LLMConfig
) -> None:
    """Given the scene's vocabulary, a flow condition on an object no stage names ('the block')
    is accepted on the first answer; without it the same answer goes back to the model."""
    from geomanip.perception.selection import LabelSelector

    llm_server.push(HAMMER_WITH_BLOCK_FLOW)
    result = _planner(llm_config).plan(HAMMER_TASK, scene=LabelSelector.for_metaworld("hammer"))
    assert len(result.attempts) == 1 and result.dropped == ()
    assert result.program.stages[2].flow is not None
    llm_server.push(*[HAMMER_WITH_BLOCK_FLOW] * llm_config.repair_attempts)
    with pytest.raises(LLMError, match="names 'the block'"):
        _planner(llm_config, strict=True).plan(HAMMER_TASK + " ")  # no scene


# --------------------------------------------------------------------------- degraded acceptance

DEGRADABLE = """```
- "grasp the basketball" stage: (stage 1)
  - <"grasp", "the body of the basketball">
  - <"flow constraints", "the crowd cheers loudly"> (go to stage 1 if not satisfied)
- "lift the ball" stage: (stage 2)
  - <"sub-goal constraints", "the center of the body of the basketball", "the area of the surface of the table", "the center of the body of the basketball is above the area of the surface of the table by 20 centimeters">
  - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball dances happily near the center of the rim of the hoop">
- "move over the hoop" stage: (stage 3)
  - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball is directly above the center of the rim of the hoop by 10 centimeters">
- "drop the ball" stage: (stage 4)
  - <"release">
```
"""


def test_last_answer_is_accepted_without_what_cannot_run(
    llm_server: ScriptedServer, llm_config: LLMConfig
) -> None:
    """A repeated answer with one unreadable constraint and one undecidable flow is refused on
    the first attempts and accepted on the last with exactly those left out (recorded with
    stage, kind, text and error); everything else is the model's program."""
    n = llm_config.repair_attempts
    llm_server.push(*[DEGRADABLE] * n)
    result = _planner(llm_config).plan(TASK)
    assert len(result.attempts) == n
    assert all(a.error for a in result.attempts[:-1]) and result.attempts[-1].error is None
    dropped = {(d.stage, d.kind, d.text) for d in result.dropped}
    assert dropped == {
        (2, "sub-goal constraint", "the center of the body of the basketball dances happily "
                                   "near the center of the rim of the hoop"),
        (1, "flow", "the crowd cheers loudly (go to stage 1 if not satisfied)"),
    }
    assert all(d.error for d in result.dropped)
    prog = result.program
    assert prog.stages[0].flow is None, "the undecidable flow became 'go to the next stage'"
    assert [len(s.subgoals) for s in prog.stages] == [0, 1, 1, 0]
    assert "by 20 centimeters" in prog.stages[1].subgoals[0].description
    assert [d.to_json()["kind"] for d in result.dropped] == [d.kind for d in result.dropped]


def test_strict_planner_refuses_what_the_lenient_one_degrades(
    llm_server: ScriptedServer, llm_config: LLMConfig
) -> None:
    """strict=True (and LLMConfig.strict_program) keeps refusing the repeated answer."""
    n = llm_config.repair_attempts
    llm_server.push(*[DEGRADABLE] * n)
    with pytest.raises(LLMError, match="no usable plan"):
        _planner(llm_config, strict=True).plan(TASK)
    llm_server.push(*[DEGRADABLE] * n)
    with pytest.raises(LLMError, match="no usable plan"):
        _planner(llm_config.replace(strict_program=True)).plan(TASK + ".")


@pytest.mark.parametrize("answer,why", [
    (UNSUPPORTED_RELATION, "no goal"),
    (DEGRADABLE.replace("the crowd cheers loudly", "the moon is grasped"), "the moon"),
    (BROKEN_ANSWER, "parse"),
])
def test_what_stays_refused_after_the_budget(
    llm_server: ScriptedServer, llm_config: LLMConfig, answer: str, why: str
) -> None:
    """A move stage that would lose its only sub-goal, a condition naming no part and no scene
    object, and an unreadable answer are refused on the last attempt too."""
    from geomanip.perception.selection import LabelSelector

    llm_server.push(*[answer] * llm_config.repair_attempts)
    with pytest.raises(LLMError, match="no usable plan"):
        _planner(llm_config).plan(TASK, scene=LabelSelector.for_metaworld("basketball"))


def test_the_first_answers_are_not_degraded(llm_server: ScriptedServer, llm_config: LLMConfig) -> None:
    """Degradation waits for the last attempt: a fixed second answer is taken whole."""
    llm_server.push(DEGRADABLE, TEXT_ANSWER)
    result = _planner(llm_config).plan(TASK)
    assert len(result.attempts) == 2 and result.dropped == ()
