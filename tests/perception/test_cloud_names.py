"""Cost code is served clouds under the names the model writes: every such name maps to the
served part it means (by the perception mapping), and the sandbox serves the same points under
the exact string written."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.constraints.code_terms import ROBOT_PARTS, StaticCodeSource, code_clouds
from geomanip.execution.code_compile import CodeFallbackCompiler, NamedClouds
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.perception.cloud_names import cloud_aliases, resolve_cloud_name, string_constants
from geomanip.perception.selection import LabelSelector
from geomanip.planning.library import load_program
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.sandbox import CostCodeSession

pytestmark = pytest.mark.timeout(60)

LIBRARY_TASKS = [
    "assembly", "basketball", "button-press", "button-press-topdown", "door-close", "door-open",
    "faucet-close", "faucet-open", "hammer", "handle-press", "shelf-place",
]  # fmt: skip

HOOP = PartRef("body", "red hoop")
BALL = PartRef("body", "basketball")
SERVED = [BALL, HOOP, *ROBOT_PARTS]


@pytest.mark.parametrize("task", LIBRARY_TASKS)
def test_every_served_key_and_every_reference_text_names_its_own_part(task: str) -> None:
    """For the parts a library program serves, each key and each tuple reference ("the center
    of the rim of the hoop") resolves to its own part, with and without the scene vocabulary."""
    program = load_program("metaworld", task).program
    served = [*program.parts, *ROBOT_PARTS]
    selector = LabelSelector.for_metaworld(task)
    for p in served:
        assert resolve_cloud_name(p.key, served, selector) == p
    for st in program.stages:
        for c in st.constraints:
            for ref in c.refs:
                for sel in (selector, None):
                    assert resolve_cloud_name(ref.text, served, sel) == ref.part_ref, (ref.text, sel)


@pytest.mark.parametrize(
    ("name", "meant"),
    [
        ("the red hoop", HOOP),
        ("The Red-Hoop", HOOP),
        ("red hoop", HOOP),
        ("the center of the red hoop", HOOP),
        ("the hoop", HOOP),  # a synonym of the same scene object, by the perception mapping
        ("the basket", HOOP),
        ("the orange ball", BALL),
        ("the basketball", BALL),
        ("the center of the ball", BALL),
        ("gripper", PartRef("gripper", "robot")),
        ("the end effector", PartRef("gripper", "robot")),
        ("the approach direction of the gripper", PartRef("gripper approach", "robot")),
    ],
)
def test_names_a_model_writes_find_the_served_part(name: str, meant: PartRef) -> None:
    assert resolve_cloud_name(name, SERVED, LabelSelector.for_metaworld("basketball")) == meant


def test_names_of_nothing_served_stay_unknown() -> None:
    selector = LabelSelector.for_metaworld("basketball")
    for name in ("the teapot", "the backboard", "x", "stage_2_subgoal_constraint1"):
        assert resolve_cloud_name(name, SERVED, selector) is None, name


def test_string_constants_and_aliases_come_from_the_code() -> None:
    code = ('def f():\n    name = "the red hoop"\n    return get_point_cloud(name, -1)\n'
            'def g():\n    return get_point_cloud("the body of the basketball", -1)\n')
    assert string_constants(code) == ("the red hoop", "the body of the basketball")
    assert string_constants("def (:") == ()
    assert cloud_aliases(code, SERVED, LabelSelector.for_metaworld("basketball")) == {"the red hoop": HOOP}


HOOP_PTS = np.array([[0.0, 0.8, 0.25], [0.1, 0.8, 0.25], [0.05, 0.85, 0.25]])
BALL_PTS = np.array([[0.0, 0.6, 0.05], [0.02, 0.6, 0.05]])
START = Pose(np.eye(3), np.array([0.01, 0.6, 0.05]))
CODE = '''
def stage_2_subgoal_constraint1():
    ball = get_point_cloud("the ball", -1).mean(axis=0)
    hoop = get_point_cloud("the red hoop", -1).mean(axis=0)
    return float(np.linalg.norm(ball - hoop))
'''


def test_the_sandbox_serves_the_cloud_under_the_name_written() -> None:
    """Code that asks for "the red hoop" and "the ball" (served as "the body of …") runs and
    sees those parts' points; the moving ball stays moving under its alias."""
    clouds = code_clouds(PartClouds({HOOP: HOOP_PTS, BALL: BALL_PTS}), START, BALL)
    record: dict[str, str] = {}
    named = NamedClouds.of(clouds, LabelSelector.for_metaworld("basketball"), record)
    with CostCodeSession(CODE, named, required=["stage_2_subgoal_constraint1"]) as session:
        x0 = np.concatenate([START.translation, np.zeros(3)])
        expected = float(np.linalg.norm(BALL_PTS.mean(axis=0) - HOOP_PTS.mean(axis=0)))
        assert session.evaluate("stage_2_subgoal_constraint1", x0)[0] == pytest.approx(expected)
        up = x0 + np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])  # the held ball rises with the hand
        moved = float(np.linalg.norm(BALL_PTS.mean(axis=0) + [0, 0, 0.1] - HOOP_PTS.mean(axis=0)))
        assert session.evaluate("stage_2_subgoal_constraint1", up)[0] == pytest.approx(moved)
        assert "the ball" in session.clouds.moving and "the red hoop" not in session.clouds.moving
    assert record == {"the ball": BALL.key, "the red hoop": HOOP.key}


def test_the_code_compiler_records_the_aliases_it_served() -> None:
    refs = (GeometricRef("center", "body", "basketball"), GeometricRef("center", "body", "red hoop"))
    stage = Stage("carry", StageKind.MOVE, subgoals=(
        Constraint(ConstraintKind.SUBGOAL, refs, "the center of the body of the basketball is above "
                   "the center of the body of the red hoop by 10 cm"),))
    program = TaskProgram("dunk", (Stage("grasp", StageKind.GRASP, grasp_target=BALL), stage))
    with CodeFallbackCompiler(program, StaticCodeSource(CODE), "code",
                              selector=LabelSelector.for_metaworld("basketball")) as compiler:
        compiled = compiler(stage, PartClouds({HOOP: HOOP_PTS, BALL: BALL_PTS}), START, BALL)
        assert len(compiled.code_terms) == 1
    assert compiler.to_json()["cloud_aliases"] == {"the ball": BALL.key, "the red hoop": HOOP.key}
