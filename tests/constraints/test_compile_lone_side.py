"""compile_stage reads a lone one-axis horizontal side relation ("behind B by d") as "directly":
its cost is 0 only on B's line; vertical ones and stages with several placing sub-goals are
unchanged; every built-in program compiles to the same costs as with the rule off."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.constraints.compile import compile_stage
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.planning.library import library_tasks, load_program
from geomanip.program.ir import Constraint, ConstraintKind, PartRef, Stage, StageKind

BUTTON = PartRef("button", "red button")
BALL = PartRef("body", "ball")
TABLE = PartRef("surface", "table")
BUTTON_C = np.array([0.1, 0.8, 0.15])
START = Pose(np.eye(3), np.array([0.0, 0.5, 0.3]))


def _grid(c: np.ndarray, half: float = 0.02, n: int = 4) -> np.ndarray:
    ax = np.linspace(-half, half, n)
    return np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3) + c


CLOUDS = PartClouds({BUTTON: _grid(BUTTON_C), BALL: _grid(np.array([0.0, 0.5, 0.25])),
                     TABLE: _grid(np.array([0.0, 0.6, 0.0]), 0.3)})


def _stage(*descs: str) -> Stage:
    return Stage("s", StageKind.MOVE, None,
                 tuple(Constraint(ConstraintKind.SUBGOAL, (), d) for d in descs), ())


def _x(t: np.ndarray) -> np.ndarray:
    return np.concatenate([t, np.zeros(3)])


BEHIND = "the center of the gripper of the robot is behind the center of the button of the red button by 10 cm"


@pytest.mark.parametrize("desc, offset", [
    (BEHIND, np.array([0.0, -0.10, 0.0])),
    ("the center of the gripper of the robot is in front of the center of the button of the red button by 5 cm",
     np.array([0.0, 0.05, 0.0])),
    ("the center of the gripper of the robot is to the left of the center of the button of the red button by 4 cm",
     np.array([-0.04, 0.0, 0.0])),
    ("the center of the gripper of the robot is to the right of the center of the button of the red button by 4 cm",
     np.array([0.04, 0.0, 0.0])),
])
def test_lone_horizontal_side_is_zero_only_on_the_aligned_point(desc: str, offset: np.ndarray) -> None:
    """A lone horizontal side: cost 0 at B + d·side, > 0 where only the one axis holds."""
    cs = compile_stage(_stage(desc), CLOUDS, START, None)
    assert cs.read_directly == (desc,)
    assert cs.subgoal[0].info.get("read_directly") is True
    term = cs.subgoal[0]
    aligned = BUTTON_C + offset
    assert term.value(_x(aligned)) < 1e-3
    misaligned = aligned + np.array([0.03, 0.0, 0.05]) if offset[0] == 0 else aligned + np.array([0.0, 0.04, 0.05])
    assert term.value(_x(misaligned)) > 0.04
    off = compile_stage(_stage(desc), CLOUDS, START, None, lone_side_directly=False)
    assert off.read_directly == ()
    assert off.subgoal[0].value(_x(misaligned)) < 1e-3  # as written: one axis only


def test_lone_vertical_side_stays_height_only() -> None:
    """'above B by d' alone is a lift: any horizontal place at that height costs 0."""
    desc = "the center of the gripper of the robot is above the center of the button of the red button by 10 cm"
    cs = compile_stage(_stage(desc), CLOUDS, START, None)
    assert cs.read_directly == ()
    assert cs.subgoal[0].value(_x(BUTTON_C + np.array([0.2, -0.3, 0.1]))) < 1e-3


def test_several_placing_subgoals_keep_their_one_axis_reading() -> None:
    """With a second placing sub-goal the side relation stays one-axis."""
    descs = (BEHIND, "the center of the gripper of the robot is above the center of the button of the red button by 5 cm")
    cs = compile_stage(_stage(*descs), CLOUDS, START, None)
    assert cs.read_directly == ()
    p = BUTTON_C + np.array([0.07, -0.10, 0.05])
    assert all(t.value(_x(p)) < 1e-3 for t in cs.subgoal)


def test_angle_subgoals_do_not_count_as_placing() -> None:
    """An angle beside the lone side relation leaves the rule on (angles do not place)."""
    descs = (BEHIND, "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table")
    cs = compile_stage(_stage(*descs), CLOUDS, START, None)
    assert cs.read_directly == (BEHIND,)


def test_side_of_its_initial_position_or_of_a_plane_is_not_read_directly() -> None:
    """'behind its initial position' and 'behind the surface of the table' stay one-axis."""
    for desc in ("the center of the gripper of the robot is behind its initial position by 10 cm",
                 "the center of the gripper of the robot is behind the surface of the table by 10 cm"):
        assert compile_stage(_stage(desc), CLOUDS, START, None).read_directly == ()


@pytest.mark.parametrize("pushes", [False, True])
def test_builtin_programs_compile_to_the_same_costs_with_the_rule_off(pushes: bool) -> None:
    """Every stage of every built-in program: identical costs with and without the rule."""
    rng = np.random.default_rng(0)
    for task in library_tasks("metaworld"):
        prog = load_program("metaworld", task).program
        parts = [p for p in prog.parts if not p.is_robot]
        clouds = PartClouds({p: _grid(rng.uniform([-0.3, 0.4, 0.0], [0.3, 0.9, 0.3]),
                                      float(rng.uniform(0.01, 0.05)), 5) for p in parts})
        start = Pose(so3_exp(rng.normal(0, 0.1, 3)), rng.uniform([-0.2, 0.4, 0.1], [0.2, 0.7, 0.3]))
        held: PartRef | None = None
        for stage in prog.stages:
            if stage.kind is StageKind.GRASP:
                held = stage.grasp_target
            kw = {"contact_pushes": pushes}
            on = compile_stage(stage, clouds, start, held, **kw)
            off = compile_stage(stage, clouds, start, held, lone_side_directly=False, **kw)
            assert on.read_directly == (), (task, stage.name)
            X = np.concatenate([rng.uniform([-0.3, 0.3, 0.0], [0.3, 0.9, 0.4], (5, 3)),
                                rng.normal(0, 0.1, (5, 3))], axis=1)
            np.testing.assert_allclose(on.cost_matrix(X), off.cost_matrix(X), err_msg=f"{task} {stage.name}")
            if stage.kind is StageKind.RELEASE:
                held = None
