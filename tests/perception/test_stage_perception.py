"""A stage perceives only what it reads: a name that cannot be perceived fails the stage that
uses it, cleanly, and never an earlier stage (real MetaWorld episodes)."""

from __future__ import annotations

from collections.abc import Sequence

import pytest

from geomanip.envs.base import Observation
from geomanip.errors import PerceptionError
from geomanip.execution.conditions import PredicateRegistry
from geomanip.execution.episode import (
    EpisodeConfig,
    LabelPerceiver,
    perceived_parts,
    run_metaworld_episode,
)
from geomanip.execution.executor import ExecutorConfig, Perception, StageExecutor
from geomanip.execution.stage_machine import run_program
from geomanip.program.ir import PartRef
from geomanip.program.text import parse_program

pytestmark = pytest.mark.timeout(120)

APPROACH = ('<"sub-goal constraints", "the heading direction of the gripper approach of the robot", '
            '"the plane of the surface of the table", "the heading direction of the gripper approach '
            'of the robot is parallel to the normal of the surface of the table">')


def program(stage3_part: str) -> str:
    return (
        '- "put the basketball into the hoop":\n'
        '  - "grasp the basketball" stage: (stage 1)\n'
        '    - <"grasp", "the body of the basketball">\n'
        f'    - {APPROACH}\n'
        '  - "lift the ball" stage: (stage 2)\n'
        '    - <"sub-goal constraints", "the center of the body of the basketball", "the center of the rim of the hoop", '
        '"the center of the body of the basketball is above the center of the rim of the hoop by 10 cm">\n'
        '  - "over the target" stage: (stage 3)\n'
        f'    - <"sub-goal constraints", "the center of {stage3_part}", "the center of the rim of the hoop", '
        f'"the center of {stage3_part} is directly above the center of the rim of the hoop by 5 cm">\n'
    )


def test_an_unknown_object_in_stage_3_fails_stage_3_only() -> None:
    """Stage 3 names "the spout of the teapot": stages 1 and 2 run (the grasp holds), stage 3
    fails with the perception error listing the scene's names, and the episode returns."""
    text = program("the spout of the teapot")
    result = run_metaworld_episode(EpisodeConfig("basketball", seed=0, max_replans=1),
                                   program=parse_program(text), program_text=text)
    stages = {s["stage"]: s for s in result.stages}
    assert stages[1]["ok"] and stages[2]["ok"], result.stages
    assert not stages[3]["ok"]
    assert "teapot" in stages[3]["message"] and "basketball hoop" in stages[3]["message"]


def test_a_model_name_for_the_held_object_in_stage_3_is_perceived_at_the_grasp() -> None:
    """Stage 3 names "the bottom surface of the basketball": it maps (the ball's lowest
    layer), is perceived while the ball is still visible and carried with the hand."""
    text = program("the bottom surface of the basketball")
    prog = parse_program(text)
    assert PartRef("bottom surface", "basketball") in perceived_parts(prog)
    result = run_metaworld_episode(EpisodeConfig("basketball", seed=0), program=prog, program_text=text)
    assert all(s["ok"] for s in result.stages), result.stages
    mappings = [p["mapping"] for rep in result.perception for p in rep.get("parts", [])]
    assert any("bottom surface" in m and "op 'bottom surface'" in m for m in mappings)


class FailingFor:
    """The label perceiver, except that one part cannot be perceived (a stand-in for any
    perception failure of a part a later stage names)."""

    needs_rgb = False

    def __init__(self, inner: LabelPerceiver, bad: PartRef) -> None:
        self.inner, self.bad = inner, bad

    def __call__(self, obs: Observation, parts: Sequence[PartRef]) -> Perception:
        if self.bad in parts:
            raise PerceptionError(f"{self.bad.key!r} cannot be perceived")
        return self.inner(obs, parts)


def test_a_part_of_the_held_object_that_fails_perception_fails_only_its_stage() -> None:
    """The grasp perceives the later stages' parts of its object where it can: one that fails
    is recorded as unresolved, the grasp still holds, and stage 3, which reads it, fails."""
    from geomanip.execution.episode import make_env

    ghost = PartRef("seam", "basketball")
    prog = parse_program(program("the seam of the basketball"))
    env = make_env(EpisodeConfig("basketball", seed=0))
    try:
        env.reset(0)
        perceiver = FailingFor(LabelPerceiver(env, "basketball"), ghost)
        executor = StageExecutor(env, prog, perceiver, ExecutorConfig(camera="corner", max_replans=1,
                                                                       observe_rgb=False),
                                 parts=perceived_parts(prog))
        executor.begin()
        run_program(prog, executor, PredicateRegistry(), max_transitions=20)
        ok = {r.stage: r.ok for r in executor.records}
        assert ok[1] and ok[2] and not ok[3], [(r.stage, r.message) for r in executor.records]
        assert "cannot be perceived" in executor.records[-1].message
        unresolved = [u["part"] for rep in executor.perception_reports for u in rep.get("unresolved", [])]
        assert ghost.key in unresolved
    finally:
        env.close()
