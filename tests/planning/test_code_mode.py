"""Code mode end to end: the real openai client, the scripted server, the sandbox, the solver."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.constraints.code_terms import CodeTerm, compile_stage_with_fallback
from geomanip.errors import LLMError
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.llm.client import LLMClient
from geomanip.planning.code_mode import LLMCodeSource, code_request_messages, stage_text
from geomanip.program.ir import Constraint, ConstraintKind, GeometricRef, PartRef, Stage, StageKind
from geomanip.solver.subgoal import solve_subgoal
from tests.llm.server import ScriptedServer, config_for

CUP = PartRef("body", "cup")
CUP_CENTER = np.array([0.5, 0.0, 0.1])
START = Pose(np.eye(3), np.array([0.3, 0.2, 0.3]))
GRIPPER = GeometricRef("center", "gripper", "robot")
CUP_REF = GeometricRef("center", "body", "cup")
UNUSUAL = "the center of the gripper of the robot hovers 15 cm from the center of the body of the cup, level with it"

STAGE = Stage(
    "hover beside the cup",
    StageKind.MOVE,
    subgoals=(Constraint(ConstraintKind.SUBGOAL, (GRIPPER, CUP_REF), UNUSUAL),),
)

GOOD = '''I will compare the centres.

```python
def stage_2_subgoal_constraint1():
    """<"sub-goal constraints", "the center of the gripper of the robot", "the center of the body of the cup", "hovers 15 cm from, level with">"""
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    c = get_point_cloud("the body of the cup", -1).mean(axis=0)
    horizontal = np.linalg.norm(g[:2] - c[:2])
    return abs(horizontal - 0.15) + abs(g[2] - c[2])
```
'''

HOSTILE = '''```python
import subprocess

def stage_2_subgoal_constraint1():
    subprocess.run(["true"])
    return 0.0
```'''

WRONG_NAME = '''```python
def stage_2_subgoal_constraint1():
    g = get_point_cloud("the gripper of the robot", -1).mean(axis=0)
    c = get_point_cloud("cup", -1).mean(axis=0)
    return float(np.linalg.norm(g - c))
```'''

MISSING = '''```python
def stage_1_subgoal_constraint1():
    return 0.0
```'''


def cup_cloud() -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = np.stack([0.04 * np.cos(a), 0.04 * np.sin(a), np.zeros_like(a)], axis=1)
    return np.concatenate([ring + CUP_CENTER + [0, 0, dz] for dz in (-0.02, 0.02)])


CLOUDS = PartClouds({CUP: cup_cloud()})


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    with ScriptedServer() as s:
        yield s


@pytest.fixture
def client(server: ScriptedServer, tmp_path: Path) -> LLMClient:
    return LLMClient(config_for(server, tmp_path / "cache"))


def test_rejected_constraint_becomes_code_and_is_solved(server: ScriptedServer, client: LLMClient, tmp_path: Path) -> None:
    """A hostile answer is refused and repaired; the accepted cost is 0 on the target circle,
    > 0 off it, and the sub-goal solver drives it below tolerance."""
    server.push(HOSTILE, GOOD)
    source = LLMCodeSource(client, task="hover beside the cup", max_attempts=3, run_dir=tmp_path / "runs")
    with compile_stage_with_fallback(STAGE, CLOUDS, START, None, code_source=source, stage_number=2) as fb:
        (term,) = fb.subgoal
        assert isinstance(term, CodeTerm) and term.function == "stage_2_subgoal_constraint1"
        assert len(source.last_attempts) == 2
        assert "import" in (source.last_attempts[0].error or "")
        on = np.concatenate([CUP_CENTER + [0.15, 0.0, 0.0], np.zeros(3)])
        off = np.concatenate([CUP_CENTER + [0.05, 0.0, 0.1], np.zeros(3)])
        assert term.value(on) == pytest.approx(0.0, abs=1e-12)
        assert term.value(off) == pytest.approx(0.2, abs=1e-12)
        result = solve_subgoal(fb.subgoal, START)
        assert result.satisfied, result.costs
        g = result.pose.translation
        assert abs(np.linalg.norm(g[:2] - CUP_CENTER[:2]) - 0.15) < term.tolerance
        assert abs(g[2] - CUP_CENTER[2]) < term.tolerance
    assert (tmp_path / "runs" / "cost_code_001" / "cost_code_attempt_2.json").exists()


def test_request_names_functions_parts_and_knowledge(server: ScriptedServer, client: LLMClient) -> None:
    """The question names the exact function, the served parts and carries the knowledge."""
    server.push(GOOD)
    with compile_stage_with_fallback(STAGE, CLOUDS, START, None, code_source=LLMCodeSource(client),
                                     stage_number=2):
        pass
    (req,) = server.requests
    system, user = req["messages"]
    assert "eigenvector" in system["content"]  # the geometric knowledge
    text = user["content"]
    assert "`stage_2_subgoal_constraint1()`" in text and UNUSUAL in text
    assert '"the body of the cup"' in text and '"the gripper approach of the robot"' in text
    assert "(stage 2)" in text


def test_runtime_error_lists_parts_and_is_repaired(server: ScriptedServer, client: LLMClient) -> None:
    """A wrong part name fails in the worker; the error (with the known parts) goes back."""
    server.push(MISSING, WRONG_NAME, GOOD)
    source = LLMCodeSource(client, max_attempts=3)
    with compile_stage_with_fallback(STAGE, CLOUDS, START, None, code_source=source, stage_number=2):
        pass
    errors = [a.error or "" for a in source.last_attempts]
    assert "stage_2_subgoal_constraint1" in errors[0]
    assert "known parts" in errors[1] and "the body of the cup" in errors[1]
    assert "could not be used" in server.requests[2]["messages"][-1]["content"]


def test_no_usable_code_raises(server: ScriptedServer, client: LLMClient) -> None:
    server.push(HOSTILE, HOSTILE)
    with pytest.raises(LLMError, match="no usable cost_code after 2"):
        compile_stage_with_fallback(STAGE, CLOUDS, START, None, code_source=LLMCodeSource(client, max_attempts=2),
                                    stage_number=2)


def test_stage_text_is_numbered_and_messages_carry_the_image() -> None:
    assert "(stage 3)" in stage_text(STAGE, 3)
    empty_move = Stage("wait", StageKind.MOVE)  # the printer refuses a move stage without constraints
    assert stage_text(empty_move, 4).startswith('- "wait" stage: (stage 4)')
    from geomanip.constraints.code_terms import CodeFunction, CodeRequest, code_clouds

    req = CodeRequest(1, STAGE, (CodeFunction("stage_1_subgoal_constraint1", STAGE.subgoals[0]),),
                      code_clouds(CLOUDS, START, None))
    msgs = code_request_messages(req, "t", image=np.zeros((4, 4, 3), np.uint8))
    assert [p["type"] for p in msgs[1]["content"]] == ["text", "image_url"]
