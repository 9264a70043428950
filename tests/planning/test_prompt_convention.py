"""The planning prompt states the world frame, and what it states is what the relations and
the flow predicates compute."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.planning import prompts

DIRECTIONS = [
    ("in front of", (0.0, 1.0, 0.0)),
    ("behind", (0.0, -1.0, 0.0)),
    ("to the right of", (1.0, 0.0, 0.0)),
    ("to the left of", (-1.0, 0.0, 0.0)),
    ("above", (0.0, 0.0, 1.0)),
    ("below", (0.0, 0.0, -1.0)),
]


def test_the_plan_prompt_states_the_world_frame() -> None:
    """The system prompt says x right, y away from the robot (front; behind = toward the
    robot), z up, and where the robot stands."""
    text = " ".join(prompts.planner_system_prompt().split())
    for phrase in ("x points right", "y points away from the robot", "z points up",
                   '"in front of" / "forward" is larger y', "toward the robot",
                   "front edge of the table", "along +y"):
        assert phrase in text, phrase


def test_code_prompts_state_the_same_frame() -> None:
    """The cost-code prompts name the robot, not the viewer, as what +y points away from."""
    for name in ("code_rules", "code_request"):
        text = " ".join(prompts.load_prompt(name).split())
        assert "away from the robot" in text and "viewer" not in text, name


@pytest.mark.parametrize(("words", "axis"), DIRECTIONS)
def test_the_relations_read_direction_words_in_the_stated_frame(words: str, axis: tuple[float, float, float]) -> None:
    """'the gripper is <words> the ball by 8 cm' is within its tolerance with the gripper 8 cm along the
    prompt's axis for those words and beyond it 8 cm the other way."""
    from geomanip.constraints.compile import compile_relation
    from geomanip.constraints.relations import parse_description
    from geomanip.geometry.clouds import PartClouds
    from geomanip.geometry.pose import Pose
    from geomanip.program.ir import PartRef

    ball = PartRef("body", "ball")
    centre = np.array([0.0, 0.7, 0.1])
    rng = np.random.default_rng(0)
    v = rng.normal(size=(200, 3))
    pts = centre + 0.02 * v / np.linalg.norm(v, axis=1, keepdims=True)
    clouds = PartClouds(current={ball: pts}, initial={ball: pts})
    rel = parse_description(
        f"the center of the gripper of the robot is {words} the center of the body of the ball by 8 cm", ())
    costs, tolerance = [], 0.0
    for sign in (1.0, -1.0):
        hand = centre + sign * 0.08 * np.asarray(axis)
        term = compile_relation(rel, clouds, Pose(np.eye(3), hand), None)
        costs.append(float(term.value(np.concatenate([hand, np.zeros(3)]))))
        tolerance = term.tolerance
    assert costs[0] <= tolerance < costs[1], (words, costs, tolerance)


def test_flow_directions_are_the_relations_sides() -> None:
    """The flow predicates' world directions ("moved to the left") are the geometry's side
    vectors (one frame for sub-goals and flows)."""
    from geomanip.execution.predicates import WORLD_DIRECTIONS
    from geomanip.geometry.features import Side

    for word, side in (("left", Side.LEFT), ("right", Side.RIGHT), ("front", Side.FRONT),
                       ("back", Side.BACK), ("up", Side.TOP), ("down", Side.BOTTOM)):
        assert np.allclose(WORLD_DIRECTIONS[word], side.vector), word
