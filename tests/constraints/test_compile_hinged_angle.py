"""compile_stage (contact_pushes): an angle-only sub-goal on a part the gripper does not hold
becomes a turn about its object's hinge / base when one is perceived (by the angle between
the part's direction and the goal's, the sense that brings the part to B), and is left as is,
with the reason recorded, when none is."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.constraints.compile import compile_stage
from geomanip.constraints.relation_types import Angular, Rotate
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.program.text import parse_program

RNG = np.random.default_rng(2)
HINGE = np.array([-0.2, 0.8, 0.0])


def _door(theta: float) -> np.ndarray:
    """A door panel 40 cm wide, 2 cm thick, 30 cm tall, hinged at HINGE, its width along
    (cos θ, sin θ) from the hinge (θ = 0: closed, in the plane y = 0.8)."""
    s = RNG.uniform(0.02, 0.4, 800)
    t = RNG.uniform(-0.01, 0.01, 800)
    z = RNG.uniform(0.0, 0.3, 800)
    w = np.array([np.cos(theta), np.sin(theta), 0.0])
    n = np.array([-np.sin(theta), np.cos(theta), 0.0])
    return HINGE + s[:, None] * w + t[:, None] * n + z[:, None] * np.array([0.0, 0.0, 1.0])


TEXT = """- "close the door":
  - "shut it" stage: (stage 1)
    - <"sub-goal constraints", "the plane of the door", "the plane of the front of the cabinet", "the plane of the door is parallel to the plane of the front of the cabinet">
"""


def _clouds(theta: float, hinge: bool = True) -> tuple[PartClouds, object]:
    prog = parse_program(TEXT)
    stage = prog.stages[0]
    refs = {r.part_ref for c in stage.constraints for r in c.refs}
    door = next(p for p in refs if p.obj == "door")
    front = next(p for p in refs if p.obj == "cabinet")
    cab = RNG.uniform([0.2, 0.79, 0.0], [0.5, 0.81, 0.3], (400, 3))
    cur = {door: _door(theta), front: cab}
    if hinge:
        from geomanip.program.ir import PartRef

        cur[PartRef("hinge", "door")] = HINGE + RNG.uniform([-0.005, -0.005, 0.0], [0.005, 0.005, 0.3], (200, 3))
    return PartClouds(current=cur, initial=cur), stage


START = Pose(np.eye(3), np.array([0.0, 0.5, 0.3]))


@pytest.mark.parametrize("theta_deg", [-90.0, -60.0, -30.0])
def test_an_angle_goal_on_a_hinged_part_is_a_turn_about_the_hinge(theta_deg: float) -> None:
    """An open door (its free end swung towards the robot by θ) and 'the plane of the door is
    parallel to the front of the cabinet': a given-sense turn of the door's centre about the
    hinge by −θ (closing it, not swinging it on to 180°), recorded."""
    clouds, stage = _clouds(np.radians(theta_deg))
    cs = compile_stage(stage, clouds, START, None, contact_pushes=True)  # type: ignore[arg-type]
    rel = cs.subgoal_relations[0]
    assert isinstance(rel, Rotate) and rel.axis.part == "hinge" and rel.a.geometry == "center"
    assert cs.contact is not None and cs.contact.sense_given and cs.contact.arc is not None
    _c, u, angle = cs.contact.arc
    assert float(np.degrees(angle * np.sign(u[2]))) == pytest.approx(-theta_deg, abs=4.0)
    assert len(cs.hinged_angles) == 1 and "a turn of" in cs.hinged_angles[0]


def test_without_a_hinge_the_angle_goal_is_left_as_is_and_says_why() -> None:
    """No hinge or base part of the door perceived: the angle goal stays (no push), and the
    record says why."""
    clouds, stage = _clouds(np.radians(-60.0), hinge=False)
    cs = compile_stage(stage, clouds, START, None, contact_pushes=True)  # type: ignore[arg-type]
    assert isinstance(cs.subgoal_relations[0], Angular) and cs.contact is None
    assert "no hinge or base part" in cs.hinged_angles[0]


def test_without_contact_pushes_nothing_is_converted() -> None:
    """The conversion belongs to contact pushes (the executor's move stages) only."""
    clouds, stage = _clouds(np.radians(-60.0))
    cs = compile_stage(stage, clouds, START, None)  # type: ignore[arg-type]
    assert isinstance(cs.subgoal_relations[0], Angular) and cs.hinged_angles == ()
