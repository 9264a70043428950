"""Turn direction words and relation verbs inside names: "rotates … by 90 degrees to the left
/ to the right / toward the robot / away from the robot / upwards" carries that world direction
(:attr:`Rotate.toward`), "clockwise" / "counter-clockwise" / "anticlockwise" the angle's sign,
and neither leaks into a reference; a verb word right after an article is a noun ("the handle
of the press"), so it never picks the relation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.relation_types import AlignAxis, Aligned, Orbit, Rotate
from geomanip.constraints.relations import parse_description
from geomanip.geometry.features import Side
from geomanip.program.ir import GeometricRef

G = GeometricRef
LEVER = G("center", "handle", "faucet")
BASE_AXIS = G("axis", "base", "faucet")
BASE = "the center of the handle of the faucet rotates around the axis of the base of the faucet by 90 degrees"

SENSES = [
    ("", 1.0, None),
    (" to the left", 1.0, Side.LEFT),
    (" to the right", 1.0, Side.RIGHT),
    (", to the right side", 1.0, Side.RIGHT),
    (" leftwards", 1.0, Side.LEFT),
    (" toward the robot", 1.0, Side.BACK),
    (" towards the robot", 1.0, Side.BACK),
    (" away from the robot", 1.0, Side.FRONT),
    (" upwards", 1.0, Side.TOP),
    (" clockwise", -1.0, None),
    (" counter-clockwise", 1.0, None),
    (" counterclockwise", 1.0, None),
    (" anticlockwise", 1.0, None),
    (" clockwise (to the right)", -1.0, Side.RIGHT),
]


@pytest.mark.parametrize(("suffix", "sign", "toward"), SENSES, ids=[s[0] or "none" for s in SENSES])
def test_a_turn_carries_its_sense_words_and_they_leave_the_references(suffix: str, sign: float,
                                                                       toward: Side | None) -> None:
    """The angle's sign, the world direction, and clean references."""
    assert parse_description(BASE + suffix) == Rotate(LEVER, BASE_AXIS, sign * math.pi / 2, toward)


def test_a_direction_word_before_the_axis_is_read_too() -> None:
    rel = parse_description("the center of the handle of the faucet turns to the left around the axis of "
                            "the base of the faucet by 90 degrees")
    assert rel == Rotate(LEVER, BASE_AXIS, math.pi / 2, Side.LEFT)


def test_an_orbit_carries_its_direction() -> None:
    rel = parse_description("the center of the gripper of the robot orbits the axis of the hinge of the door "
                            "by 30 degrees toward the robot")
    assert isinstance(rel, Orbit) and rel.toward is Side.BACK and rel.center == G("axis", "hinge", "door")


def test_a_side_of_a_reference_is_no_direction_word() -> None:
    """'the axis of the left edge of the door': 'left' names a part, the turn has no direction."""
    rel = parse_description("the center of the handle of the door rotates around the axis of the left edge "
                            "of the door by 30 degrees")
    assert isinstance(rel, Rotate) and rel.toward is None and rel.axis == G("axis", "left edge", "door")


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([None, *Side]), st.floats(-3.0, 3.0).filter(lambda x: abs(x) > 1e-3), st.booleans())
def test_printed_turns_read_back(toward: Side | None, angle: float, orbit: bool) -> None:
    """describe() of a turn with any direction reads back as the same turn."""
    rel = Orbit(LEVER, BASE_AXIS, angle, toward) if orbit else Rotate(LEVER, BASE_AXIS, angle, toward)
    assert parse_description(rel.describe()) == rel


@pytest.mark.parametrize("noun", ["press", "push button", "turn", "lift", "return", "slide"])
def test_a_verb_word_after_an_article_is_a_name_not_the_relation(noun: str) -> None:
    """'A is at the same height as B' stays a level relation whatever the objects are called."""
    a, b = G("center", "handle", noun), G("center", "base", noun)
    rel = parse_description(f"{a.text} is at the same height as {b.text}")
    assert rel == Aligned(a, b, AlignAxis.LEVEL)


def test_a_press_verb_still_presses() -> None:
    """The masking is for nouns only: 'presses the button by 2 cm' is a press."""
    rel = parse_description("the center of the gripper of the robot presses the top of the button by 2 cm")
    assert type(rel).__name__ == "Press"
