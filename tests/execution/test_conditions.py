"""Tests for flow conditions: registries, cost thresholds, scripts and yes/no questions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from numpy.typing import NDArray

from geomanip.constraints.term import CostTerm
from geomanip.envs.base import CameraIntrinsics, Observation
from geomanip.errors import FlowError
from geomanip.execution.conditions import (
    Condition,
    ConditionContext,
    PredicateRegistry,
    ScriptedCondition,
    YesNoQuestion,
    cost_below,
    normalise_condition,
    parse_yes_no,
    yes_no_question,
)
from geomanip.execution.stage_machine import StageOutcome, run_program
from geomanip.geometry.pose import Pose
from geomanip.program.ir import FlowConstraint, Stage, StageKind, TaskProgram


@dataclass
class DistanceToPoint:
    """Cost ‖t(x) − target‖ in metres: zero exactly when the gripper centre is at the target."""

    target: tuple[float, float, float]
    name: str = "the center of the gripper of the robot reaches the target"

    def value(self, x: NDArray[np.float64]) -> float:
        return float(np.linalg.norm(x[:3] - np.asarray(self.target)))

    def value_and_grad(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        d = x[:3] - np.asarray(self.target)
        v = float(np.linalg.norm(d))
        g = np.zeros(6)
        if v > 0:
            g[:3] = d / v
        return v, g


def ctx(**state: object) -> ConditionContext:
    return ConditionContext(stage=2, iteration=1, state=state)


def test_implementations_satisfy_the_condition_protocol():
    assert isinstance(DistanceToPoint((0, 0, 0)), CostTerm)
    for cond in (PredicateRegistry(), ScriptedCondition({}), YesNoQuestion(lambda q, o: "yes")):
        assert isinstance(cond, Condition)


def test_registry_matches_normalised_text_and_lists_known_names():
    reg = PredicateRegistry({"The cup is filled.": lambda c: bool(c.state["full"])})
    assert reg.evaluate("the  cup is FILLED", ctx(full=True)) is True
    assert reg.evaluate("the cup is filled", ctx(full=False)) is False
    with pytest.raises(FlowError, match="known conditions are: 'the cup is filled'"):
        reg.evaluate("the drawer is open", ctx(full=True))
    with pytest.raises(FlowError, match="already registered"):
        reg.register("the cup is filled", lambda c: True)


def test_cost_condition_holds_exactly_when_every_term_is_within_tolerance():
    terms = [DistanceToPoint((0.5, 0.0, 0.2)), DistanceToPoint((0.5, 0.0, 0.25))]

    def build(c: ConditionContext):
        return terms, np.asarray(c.state["x"], dtype=float)

    holds = cost_below(build, tolerance=0.03)
    assert holds(ctx(x=[0.5, 0.0, 0.225, 0, 0, 0]))  # 2.5 cm from both targets
    assert not holds(ctx(x=[0.5, 0.0, 0.20, 0, 0, 0]))  # 5 cm from the second
    assert not holds(ctx(x=[0.5, 0.1, 0.225, 0, 0, 0]))
    exact = cost_below(lambda c: ([terms[0]], np.array([0.5, 0.0, 0.2, 0, 0, 0])), tolerance=0.0)
    assert exact(ctx())


def test_cost_condition_rejects_bad_inputs():
    with pytest.raises(FlowError, match="tolerance"):
        cost_below(lambda c: ([], np.zeros(6)), tolerance=-1.0)
    with pytest.raises(FlowError, match="at least one cost term"):
        cost_below(lambda c: ([], np.zeros(6)), tolerance=0.1)(ctx())
    nan_term = DistanceToPoint((float("nan"), 0.0, 0.0))
    with pytest.raises(FlowError, match="non-finite"):
        cost_below(lambda c: ([nan_term], np.zeros(6)), tolerance=0.1)(ctx())


def test_cost_condition_drives_a_repeat_until_loop():
    """Each execution moves the gripper 4 cm towards z = 0.2; the loop ends within 1 cm."""
    program = TaskProgram(
        "lower",
        (Stage("lower", StageKind.MOVE, flow=FlowConstraint("the gripper is at the target")),),
    )

    def execute(number, stage, sc):
        z = max(0.2, 0.4 - 0.04 * sc.iteration)
        return StageOutcome.done(state={"x": np.array([0.5, 0.0, z, 0, 0, 0])})

    reg = PredicateRegistry(
        {
            "the gripper is at the target": cost_below(
                lambda c: (
                    [DistanceToPoint((0.5, 0.0, 0.2))],
                    np.asarray(c.state["x"], dtype=float),
                ),
                tolerance=0.01,
            )
        }
    )
    trace = run_program(program, execute, reg)
    assert trace.executions(1) == 5  # z: 0.36, 0.32, 0.28, 0.24, 0.20


def test_scripted_condition_replays_its_answers_and_refuses_to_run_past_them():
    cond = ScriptedCondition({"c": [False, True]})
    assert [cond.evaluate("c", ctx()), cond.evaluate("C.", ctx())] == [False, True]
    assert cond.asked("c") == 2
    with pytest.raises(FlowError, match="asked 3 times but its script has only 2 answers"):
        cond.evaluate("c", ctx())
    with pytest.raises(FlowError, match="scripted conditions are: 'c'"):
        cond.evaluate("d", ctx())


@pytest.mark.parametrize(
    ("answer", "expected"),
    [
        ("yes", True),
        ("Yes.", True),
        ("  YES, the cup is full", True),
        ("no", False),
        ("No.", False),
        ("false", False),
    ],
)
def test_yes_no_answers(answer, expected):
    assert parse_yes_no(answer) is expected


@pytest.mark.parametrize("answer", ["maybe", "", "the cup is full", "nothing"])
def test_unusable_answers_raise(answer):
    with pytest.raises(FlowError, match="expected an answer 'yes' or 'no'"):
        parse_yes_no(answer)


def observation(rgb: NDArray[np.uint8]) -> Observation:
    h, w = rgb.shape[:2]
    return Observation(
        camera="corner",
        rgb=rgb,
        depth_m=np.ones((h, w), np.float32),
        segmentation=np.zeros((h, w), np.int32),
        candidates=(),
        intrinsics=CameraIntrinsics(fx=10.0, fy=10.0, cx=w / 2, cy=h / 2, width=w, height=h),
        T_world_camera=np.eye(4),
        ee_pose=Pose.identity(),
        gripper_opening=1.0,
    )


def test_yes_no_question_asks_about_the_current_image():
    asked: list[str] = []

    def looks_blue(question: str, obs: Observation) -> str:
        """A stand-in vision model: 'yes' when the image is mostly blue."""
        asked.append(question)
        mean = obs.rgb.reshape(-1, 3).mean(0)
        return "Yes." if mean[2] > mean[0] else "No, it is not."

    cond = YesNoQuestion(looks_blue)
    blue = np.zeros((4, 4, 3), np.uint8)
    blue[..., 2] = 200
    red = np.zeros((4, 4, 3), np.uint8)
    red[..., 0] = 200
    c = "The cup is filled with water."
    assert cond.evaluate(c, ConditionContext(3, 1, observation=observation(blue)))
    assert not cond.evaluate(c, ConditionContext(3, 2, observation=observation(red)))
    assert asked == [yes_no_question(c)] * 2
    assert asked[0] == (
        "Is it true that the cup is filled with water? You only need to answer 'yes' or 'no'."
    )
    with pytest.raises(FlowError, match="carried no observation"):
        cond.evaluate(c, ConditionContext(3, 1))


def test_normalise_condition():
    assert normalise_condition('  "The Cup  is filled."  ') == "the cup is filled"
