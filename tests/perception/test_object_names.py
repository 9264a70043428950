"""One name per scene object across a program (geomanip.perception.object_names)."""

from __future__ import annotations

import pytest

from geomanip.constraints.relations import parse_relation
from geomanip.execution.episode import EpisodeConfig, run_metaworld_episode
from geomanip.perception.object_names import unify_object_names
from geomanip.perception.selection import LabelSelector
from geomanip.planning.library import library_tasks, load_program
from geomanip.program.ir import PartRef
from geomanip.program.text import parse_program

APPROACH = ('<"sub-goal constraints", "the heading direction of the gripper approach of the robot", '
            '"the plane of the surface of the table", "the heading direction of the gripper approach '
            'of the robot is parallel to the normal of the surface of the table">')

SYNONYMS = f'''- "put the basketball into the hoop":
  - "grasp the ball" stage: (stage 1)
    - <"grasp", "the body of the basketball">
    {APPROACH}
  - "lift the ball" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the ball", "the center of the rim of the hoop", "the center of the body of the ball is above the center of the rim of the hoop by 10 cm">
    - <"flow constraints", "the ball is grasped">
  - "over the hoop" stage: (stage 3)
    - <"sub-goal constraints", "the center of the orange ball", "the center of the rim of the hoop", "the center of the orange ball is directly above the center of the rim of the hoop by 5 cm">
  - "release" stage: (stage 4)
    - <"release">
'''


def test_every_library_program_is_unchanged() -> None:
    """The built-in programs name each object once: unification is the identity on them."""
    tasks = library_tasks("metaworld")
    assert len(tasks) == 11
    for task in tasks:
        prog = load_program("metaworld", task).program
        out = unify_object_names(prog, LabelSelector.for_metaworld(task))
        assert out.renames == {} and out.program == prog, task


def test_synonyms_of_the_held_object_become_its_grasped_name() -> None:
    """"the ball" and "the orange ball" mean the grasped basketball: refs, descriptions and
    the flow condition all name "basketball" afterwards, and every relation still parses."""
    out = unify_object_names(parse_program(SYNONYMS), LabelSelector.for_metaworld("basketball"))
    assert out.renames == {"ball": "basketball", "orange ball": "basketball"}
    objs = {p.obj for p in out.program.parts}
    assert objs == {"basketball", "hoop", "robot", "table"}
    assert out.program.stages[1].flow is not None
    assert out.program.stages[1].flow.condition == "the basketball is grasped"
    for st in out.program.stages:
        for c in st.constraints:
            assert "ball" not in c.description.replace("basketball", "")
            parse_relation(c)  # the description still names the tuple's references


def test_only_whole_names_after_the_are_rewritten() -> None:
    """Renaming "cube" leaves "the blue cube" alone (no "the blue blue cube")."""
    text = f'''- "put the blue cube onto the shelf":
  - "grasp" stage: (stage 1)
    - <"grasp", "the body of the blue cube">
    {APPROACH}
  - "lift" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the cube", "the center of the body of the blue cube", "the center of the body of the cube is above the center of the body of the blue cube by 0 cm">
'''
    out = unify_object_names(parse_program(text), LabelSelector.for_metaworld("shelf-place"))
    assert out.renames == {"cube": "blue cube"}
    desc = out.program.stages[1].subgoals[0].description
    assert desc.count("the blue cube") == 2 and "blue blue" not in desc


def test_a_name_that_means_one_part_is_kept() -> None:
    """"the backboard" is one part of the hoop: rewriting it to "the hoop" would lose the part."""
    text = f'''- "t":
  - "grasp" stage: (stage 1)
    - <"grasp", "the body of the basketball">
    {APPROACH}
  - "lift" stage: (stage 2)
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the body of the backboard", "the center of the body of the basketball is in front of the center of the body of the backboard by 10 cm">
    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", "the center of the body of the basketball is above the center of the rim of the hoop by 10 cm">
'''
    out = unify_object_names(parse_program(text), LabelSelector.for_metaworld("basketball"))
    assert "backboard" not in out.renames
    assert PartRef("body", "backboard") in out.program.parts


@pytest.mark.timeout(120)
def test_an_episode_that_calls_the_held_ball_by_synonyms_succeeds() -> None:
    """With the synonyms unified the ball is carried (moves with the hand in the solver) and
    the task succeeds; the result records the renames."""
    result = run_metaworld_episode(EpisodeConfig("basketball", seed=0),
                                   program=parse_program(SYNONYMS), program_text=SYNONYMS)
    assert result.success, (result.error, result.stages)
    assert result.to_json()["program"]["object_names"] == {"ball": "basketball",
                                                           "orange ball": "basketball"}
