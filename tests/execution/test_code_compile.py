"""The executor's code-fallback compiler: real sandbox workers, the real openai client over HTTP
to the scripted local server, the real sub-goal solver."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from geomanip.constraints.code_terms import CodeTerm, StaticCodeSource
from geomanip.constraints.compile import compile_stage
from geomanip.errors import ConfigError, RelationError
from geomanip.execution.code_compile import CodeFallbackCompiler, code_fallback_compiler
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.llm.client import LLMClient
from geomanip.planning.code_mode import LLMCodeSource
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.solver.config import SolverConfig
from geomanip.solver.subgoal import solve_subgoal
from tests.llm.server import ScriptedServer, config_for

pytestmark = pytest.mark.timeout(60)

BALL = PartRef("body", "basketball")
RIM = PartRef("rim", "hoop")
BALL_CENTER = np.array([0.02, 0.62, 0.05])
RIM_CENTER = np.array([0.0, 0.85, 0.25])
HEIGHT_M = 0.10
# The gripper holds the ball at its centre.
START = Pose(np.eye(3), BALL_CENTER.copy())

UNSUPPORTED = ("the center of the body of the basketball sits on the vertical line through the "
               "center of the rim of the hoop, 10 cm higher")
SUPPORTED = "the center of the body of the basketball is directly above the center of the rim of the hoop by 10 cm"

BALL_REF = GeometricRef("center", "body", "basketball")
RIM_REF = GeometricRef("center", "rim", "hoop")
OVER_HOOP = Stage("carry the ball over the hoop", StageKind.MOVE,
                  subgoals=(Constraint(ConstraintKind.SUBGOAL, (BALL_REF, RIM_REF), UNSUPPORTED),))
TYPED_OVER_HOOP = Stage("carry the ball over the hoop (typed)", StageKind.MOVE,
                        subgoals=(Constraint(ConstraintKind.SUBGOAL, (BALL_REF, RIM_REF), SUPPORTED),))
PROGRAM = TaskProgram("put the basketball into the hoop", (
    Stage("grasp the basketball", StageKind.GRASP, grasp_target=BALL),
    OVER_HOOP,
    Stage("release the basketball", StageKind.RELEASE),
    TYPED_OVER_HOOP,
))

COST_CODE = '''The ball must be on the hoop's vertical axis, one hand higher.

```python
def stage_2_subgoal_constraint1():
    ball = get_point_cloud("the body of the basketball", -1).mean(axis=0)
    rim = get_point_cloud("the rim of the hoop", -1).mean(axis=0)
    return float(np.linalg.norm(ball[:2] - rim[:2]) + abs(ball[2] - rim[2] - 0.10))
```
'''


def sphere(center: np.ndarray, r: float) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0, np.pi, 7), np.linspace(0, 2 * np.pi, 12, endpoint=False))
    pts = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    pts = np.unique(np.round(pts, 9), axis=0)
    return np.asarray(center + r * pts)


def ring(center: np.ndarray, r: float) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    return np.asarray(center + np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], 1))


CLOUDS = PartClouds({BALL: sphere(BALL_CENTER, 0.012), RIM: ring(RIM_CENTER, 0.05)})


def x_of(ball_center: np.ndarray) -> np.ndarray:
    """The decision vector that puts the held ball's centre at ``ball_center``."""
    return np.concatenate([START.translation + (ball_center - BALL_CENTER), np.zeros(3)])


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    with ScriptedServer() as s:
        yield s


@pytest.fixture
def source(server: ScriptedServer, tmp_path: Path) -> LLMCodeSource:
    return LLMCodeSource(LLMClient(config_for(server, tmp_path / "cache")), task=PROGRAM.task,
                         max_attempts=2, run_dir=tmp_path / "run")


def test_the_description_is_unsupported_by_the_typed_compiler() -> None:
    with pytest.raises(RelationError, match="no relation keyword"):
        compile_stage(OVER_HOOP, CLOUDS, START, BALL)
    compile_stage(TYPED_OVER_HOOP, CLOUDS, START, BALL)  # the typed wording compiles


def test_rejected_constraint_runs_as_code_and_is_solved(server: ScriptedServer, source: LLMCodeSource) -> None:
    server.push(COST_CODE)
    compiler = code_fallback_compiler(PROGRAM, source, "auto")
    compiled = compiler(OVER_HOOP, CLOUDS, START, BALL)
    (term,) = compiled.subgoal
    assert isinstance(term, CodeTerm) and term.function == "stage_2_subgoal_constraint1"
    assert compiled.path == ()
    assert [r.function for r in compiled.rejected] == ["stage_2_subgoal_constraint1"]
    assert len(server.requests) == 1
    assert "`stage_2_subgoal_constraint1()`" in server.requests[0]["messages"][1]["content"]

    # ~0 where the ball is 10 cm over the rim's centre, > 0 off it (by the offset's size).
    target = RIM_CENTER + [0.0, 0.0, HEIGHT_M]
    assert term.value(x_of(target)) == pytest.approx(0.0, abs=1e-9)
    assert term.value(x_of(target + [0.03, 0.0, 0.0])) == pytest.approx(0.03, abs=1e-9)
    assert term.value(x_of(target + [0.0, 0.0, -0.05])) == pytest.approx(0.05, abs=1e-9)
    # The finite-difference gradient points the right way (ball too high → ∂c/∂z = +1).
    _, grad = term.value_and_grad(x_of(target + [0.0, 0.0, 0.04]))
    np.testing.assert_allclose(grad[:3], [0.0, 0.0, 1.0], atol=1e-4)

    # The solver (translation only, as in MetaWorld) takes the ball there.
    res = solve_subgoal(list(compiled.subgoal), START, SolverConfig(translation_only=True))
    assert res.satisfied, res.costs
    ball = BALL_CENTER + (res.pose.translation - START.translation)
    np.testing.assert_allclose(ball, target, atol=term.tolerance)

    session = compiled.session
    assert session is not None
    pid = session.module.pid
    assert session.module.alive and not gone(pid)
    compiler.close()
    assert not session.module.alive and gone(pid)
    compiler.close()  # idempotent

    (rec,) = compiler.records
    assert (rec.stage, rec.function, rec.kind, rec.description) == (
        2, "stage_2_subgoal_constraint1", "sub-goal", UNSUPPORTED)
    assert "no relation keyword" in rec.reason and rec.compiles == 1 and rec.answers == 1
    doc = compiler.to_json()
    assert doc["mode"] == "auto" and doc["constraints"][0]["function"] == rec.function


def test_session_per_stage_and_code_reused_on_replan(server: ScriptedServer, source: LLMCodeSource) -> None:
    """Compiling again (a replan, new clouds) closes the old worker and reuses the accepted
    code without asking the model; a typed stage compiled next closes the worker too."""
    server.push(COST_CODE)
    with CodeFallbackCompiler(PROGRAM, source, "auto") as compiler:
        first = compiler(OVER_HOOP, CLOUDS, START, BALL)
        assert first.session is not None
        pid1 = first.session.module.pid
        moved_start = Pose(np.eye(3), BALL_CENTER + [0.05, -0.02, 0.03])
        moved = PartClouds({BALL: sphere(moved_start.translation, 0.012), RIM: ring(RIM_CENTER, 0.05)})
        second = compiler(OVER_HOOP, moved, moved_start, BALL)
        assert gone(pid1), "the previous stage's worker must be closed"
        assert second.session is not None and second.session.module.pid != pid1
        assert len(server.requests) == 1 and server.pending == 0  # not asked again
        res = solve_subgoal(list(second.subgoal), moved_start, SolverConfig(translation_only=True))
        assert res.satisfied, res.costs
        ball = moved_start.translation + (res.pose.translation - moved_start.translation)
        np.testing.assert_allclose(ball, RIM_CENTER + [0.0, 0.0, HEIGHT_M], atol=0.01)
        pid2 = second.session.module.pid
        typed = compiler(TYPED_OVER_HOOP, CLOUDS, START, BALL)
        assert gone(pid2)
        assert typed.session is None and typed.code_terms == ()
        assert compiler.current is typed
    (rec,) = compiler.records
    assert rec.compiles == 2 and rec.answers == 1
    assert compiler.compiles == 3
    assert len(server.requests) == 1  # a typed constraint asks nothing in auto mode


def test_typed_mode_keeps_rejecting_and_code_mode_codes_everything(server: ScriptedServer,
                                                                   source: LLMCodeSource) -> None:
    typed = CodeFallbackCompiler(PROGRAM, None, "typed")
    with pytest.raises(RelationError):
        typed(OVER_HOOP, CLOUDS, START, BALL)
    # code mode writes even the readable wording as code (here: given text, stage 4).
    code = COST_CODE.split("```python")[1].split("```")[0].replace("stage_2_", "stage_4_")
    with CodeFallbackCompiler(PROGRAM, StaticCodeSource(code), "code") as compiler:
        compiled = compiler(TYPED_OVER_HOOP, CLOUDS, START, BALL)
        (term,) = compiled.subgoal
        assert isinstance(term, CodeTerm) and term.function == "stage_4_subgoal_constraint1"
        assert compiled.rejected == ()
        assert term.value(x_of(RIM_CENTER + [0.0, 0.0, HEIGHT_M])) == pytest.approx(0.0, abs=1e-9)
    assert compiler.records[0].reason == "code mode" and compiler.records[0].answers == 0
    assert server.requests == []


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ConfigError, match="valid modes: typed, code, auto"):
        CodeFallbackCompiler(PROGRAM, None, "sometimes")
    with pytest.raises(ConfigError, match="needs a code source"):
        CodeFallbackCompiler(PROGRAM, None, "code")
    stray = Stage("release the basketball", StageKind.RELEASE)  # a copy, not the same object
    assert stray is not PROGRAM.stages[2]
    compiler = CodeFallbackCompiler(PROGRAM, None, "auto")
    with pytest.raises(ConfigError, match="2 'carry the ball over the hoop'"):
        compiler(Stage("elsewhere", StageKind.MOVE, subgoals=OVER_HOOP.subgoals), CLOUDS, START, BALL)
    assert compiler.stage_number(stray) == 3  # equal to the program's release stage
    # auto mode without a source: the rejected constraint cannot become code.
    with pytest.raises(ConfigError, match="no code source"):
        compiler(OVER_HOOP, CLOUDS, START, BALL)
