"""The wide vocabulary: contact, resting on, inside, clearance, two-point alignment, press,
return, heights, ranges, near / within, zero distances, world directions, side surfaces and
outward normals — each parses to its typed relation, prints back, and compiles to a cost that is
0 when it holds, positive when it does not, with gradients equal to central differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.compile import compile_stage
from geomanip.constraints.region import (
    REST_HEIGHT_M,
    box_signed_distance,
    contact_fn,
    inside_disk_fn,
    plane_offset_fn,
    rest_on_fn,
)
from geomanip.constraints.relation_types import (
    AlignAxis,
    Aligned,
    Clearance,
    Coincide,
    Colinear,
    Contact,
    Distance,
    Inside,
    Move,
    Positional,
    Press,
    Remains,
    Return,
)
from geomanip.constraints.relations import SUPPORTED_FORMS, parse_description, parse_relation
from geomanip.constraints.units import Band
from geomanip.errors import RelationError
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.features import Side, center
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.program.ir import Constraint, ConstraintKind, GeometricRef, PartRef, Stage, StageKind
from geomanip.program.refs import parse_ref

G = GeometricRef
BALL_C = G("center", "body", "ball")
BOX = G("area", "body", "box")
BOX_C = G("center", "body", "box")
GRIP = G("center", "gripper", "robot")
TABLE = G("area", "surface", "table")

# (description, tuple refs, expected relation)
TABLE_FORMS: list[tuple[str, tuple[GeometricRef, ...], object]] = [
    ("the center of the gripper of the robot is in contact with the body of the box", (), Contact(GRIP, BOX)),
    ("the center of the body of the ball touches the body of the box", (), Contact(BALL_C, BOX)),
    ("the center of the body of the ball is touching the center of the body of the box", (), Contact(BALL_C, BOX_C)),
    ("the center of the body of the ball rests on the body of the box", (), Contact(BALL_C, BOX, True)),
    ("the center of the body of the ball is on the box", (), Contact(BALL_C, BOX, True)),
    ("the center of the body of the ball remains in contact with the body of the box", (), Remains(Contact(BALL_C, BOX))),
    ("the center of the body of the ball touches the surface of the table", (), Coincide(BALL_C, TABLE)),
    ("the center of the body of the ball rests on the surface of the table", (), Contact(BALL_C, TABLE, True)),
    ("the center of the body of the ball is at a height of 20 cm above the surface of the table", (),
     Positional(BALL_C, TABLE, Side.TOP, Band.exactly(0.2))),
    ("the center of the body of the ball remains at a height of 20 cm above the center of the body of the box", (),
     Remains(Positional(BALL_C, BOX_C, Side.TOP, Band.exactly(0.2)))),
    ("the center of the body of the ball is 20 cm above the center of the body of the box", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.exactly(0.2))),
    ("the center of the body of the ball is held directly above the center of the body of the box by 5 cm", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.exactly(0.05), True)),
    ("the center of the body of the ball is raised 10 cm", (), Positional(BALL_C, BALL_C, Side.TOP, Band.exactly(0.1), True, True)),
    ("the center of the body of the ball is lowered by 10 cm", (), Positional(BALL_C, BALL_C, Side.BOTTOM, Band.exactly(0.1), True, True)),
    ("lift the ball by 10 cm", (), Positional(G("area", "body", "ball"), G("area", "body", "ball"), Side.TOP, Band.exactly(0.1), True, True)),
    ("the center of the body of the ball is at least 10 cm above the center of the body of the box", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.more_than(0.1))),
    ("the center of the gripper of the robot moves towards the center of the body of the box by 2 to 5 centimeters", (),
     Move(GRIP, BOX_C, True, Band.between(0.02, 0.05))),
    ("the center of the body of the ball is above the center of the body of the box between 2 and 5 cm", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.between(0.02, 0.05))),
    ("the center of the body of the ball is above the center of the body of the box by 2-5 cm", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.between(0.02, 0.05))),
    ("the center of the body of the ball is above the center of the body of the box from 2 cm to 5 cm", (),
     Positional(BALL_C, BOX_C, Side.TOP, Band.between(0.02, 0.05))),
    ("the center of the body of the ball is within 3 cm of the center of the body of the box", (),
     Distance(BALL_C, BOX_C, Band.less_than(0.03))),
    ("the center of the body of the ball is near the center of the body of the box", (), Distance(BALL_C, BOX_C, Band.less_than(0.05))),
    ("the center of the body of the ball is close to the center of the body of the box", (), Distance(BALL_C, BOX_C, Band.less_than(0.05))),
    ("the center of the body of the ball is next to the center of the body of the box", (), Distance(BALL_C, BOX_C, Band.less_than(0.05))),
    ("the center of the gripper of the robot is around the center of the handle of the mug by 0 cm", (),
     Coincide(GRIP, G("center", "handle", "mug"))),
    ("the center of the gripper of the robot is directly above the center of the handle of the mug by 0 cm", (),
     Positional(GRIP, G("center", "handle", "mug"), Side.TOP, Band.exactly(0.0), True)),
    ("the center of the body of the ball is inside the hoop", (), Inside(BALL_C, G("area", "body", "hoop"))),
    ("the center of the body of the ball is inside the opening of the hoop", (), Inside(BALL_C, G("area", "opening", "hoop"))),
    ("the center of the body of the ball is inside the ring of the hoop", (), Inside(BALL_C, G("area", "ring", "hoop"))),
    ("the center of the body of the ball is within the body of the box", (), Inside(BALL_C, BOX)),
    ("the center of the body of the ball is in the box", (), Inside(BALL_C, BOX)),
    ("the center of the body of the ball goes into the box", (), Inside(BALL_C, BOX)),
    ("put the center of the body of the ball into the box", (), Inside(BALL_C, BOX)),
    ("drop the center of the body of the ball inside the rim of the hoop", (), Inside(BALL_C, G("area", "rim", "hoop"))),
    ("the center of the body of the ball is aligned with the center of the rim of the hoop", (),
     Aligned(BALL_C, G("center", "rim", "hoop"))),
    ("the center of the body of the ball is aligned with the center of the rim of the hoop along the z axis", (),
     Aligned(BALL_C, G("center", "rim", "hoop"), AlignAxis.Z)),
    ("the center of the body of the ball is vertically aligned with the center of the rim of the hoop", (),
     Aligned(BALL_C, G("center", "rim", "hoop"), AlignAxis.Z)),
    ("the center of the body of the ball is horizontally aligned with the center of the rim of the hoop along x", (),
     Aligned(BALL_C, G("center", "rim", "hoop"), AlignAxis.X)),
    ("the center of the body of the ball is horizontally aligned with the center of the rim of the hoop", (),
     Aligned(BALL_C, G("center", "rim", "hoop"), AlignAxis.LEVEL)),
    ("the center of the gripper of the robot is vertically aligned with the center of the body of the box", (),
     Aligned(GRIP, BOX_C, AlignAxis.Z)),
    ("the center of the body of the ball is level with the center of the body of the box", (), Aligned(BALL_C, BOX_C, AlignAxis.LEVEL)),
    ("the center of the body of the ball is at the same height as the center of the body of the box", (),
     Aligned(BALL_C, BOX_C, AlignAxis.LEVEL)),
    ("the center of the body of the ball is flush with the surface of the table", (), Coincide(BALL_C, TABLE)),
    ("the center of the body of the ball is centered on the center of the body of the box", (), Aligned(BALL_C, BOX_C, AlignAxis.Z)),
    ("the center of the gripper of the robot avoids collision with the body of the box", (), Clearance(GRIP, BOX, 0.03)),
    ("the center of the gripper of the robot does not touch the body of the box", (), Clearance(GRIP, BOX, 0.03)),
    ("the center of the gripper of the robot is not touching the body of the box", (), Clearance(GRIP, BOX, 0.03)),
    ("the center of the gripper of the robot keeps clear of the body of the box by at least 5 cm", (),
     Remains(Clearance(GRIP, BOX, 0.05))),
    ("the center of the gripper of the robot stays at least 5 cm away from the center of the body of the box", (),
     Remains(Distance(GRIP, BOX_C, Band.more_than(0.05)))),
    ("the center of the body of the ball stays at least 5 cm away from the backboard of the hoop", (),
     Remains(Clearance(BALL_C, G("area", "backboard", "hoop"), 0.05))),
    ("the center of the body of the ball is more than 5 cm from the box", (), Clearance(BALL_C, BOX, 0.05)),
    ("the center of the body of the ball is above the center of the rim of the hoop by ten centimeters", (),
     Positional(BALL_C, G("center", "rim", "hoop"), Side.TOP, Band.exactly(0.1))),
    ("the center of the gripper of the robot moves up by twenty-five millimeters", (),
     Positional(GRIP, GRIP, Side.TOP, Band.exactly(0.025), True, True)),
    ("the center of the gripper of the robot keeps a distance of more than 5 cm from the center of the body of the box", (),
     Remains(Distance(GRIP, BOX_C, Band.more_than(0.05)))),
    ("the center of the gripper of the robot returns to its initial position", (), Return(GRIP)),
    ("the center of the gripper of the robot returns to the initial position", (), Return(GRIP)),
    ("the center of the gripper of the robot moves back to where it started", (), Return(GRIP)),
    ("the center of the gripper of the robot remains at its initial position", (), Remains(Return(GRIP))),
    ("the center of the body of the ball is lower than the center of the body of the box", (), Positional(BALL_C, BOX_C, Side.BOTTOM, None)),
    ("the center of the body of the ball is beneath the center of the body of the box", (), Positional(BALL_C, BOX_C, Side.BOTTOM, None)),
    ("the center of the body of the ball is on top of the center of the body of the box", (), Positional(BALL_C, BOX_C, Side.TOP, None)),
    ("the heading direction of the gripper approach of the robot points toward the center of the body of the box", (),
     Colinear(G("heading direction", "gripper approach", "robot"), BOX_C)),
    ("the heading direction of the gripper approach of the robot faces the center of the body of the box", (),
     Colinear(G("heading direction", "gripper approach", "robot"), BOX_C)),
    ("the center of the gripper of the robot approaches the center of the body of the box", (), Move(GRIP, BOX_C, True, None)),
    ("the center of the gripper of the robot presses the center of the button of the box by 2 cm", (),
     Press(GRIP, G("center", "button", "box"), Band.exactly(0.02))),
    ("the center of the gripper of the robot pushes the center of the button of the box by 2 cm", (),
     Press(GRIP, G("center", "button", "box"), Band.exactly(0.02))),
    ("the center of the button of the box is pressed by 2 cm", (), Press(GRIP, G("center", "button", "box"), Band.exactly(0.02))),
    ("the center of the body of the ball is colinear with the vertical axis of the table by 10 cm", (),
     Colinear(G("vertical axis", "body", "table"), BALL_C, Band.exactly(0.1))),
    ("the center of the body of the cube rests on the top surface of the shelf", (),
     Contact(G("center", "body", "cube"), G("top surface", "body", "shelf"), True)),
    ("the center of the gripper of the robot is at the center of the handle of the mug by 0 cm", (),
     Coincide(GRIP, G("center", "handle", "mug"))),
    ("the center of the gripper of the robot reaches the center of the handle of the mug within 2 cm", (),
     Distance(GRIP, G("center", "handle", "mug"), Band.less_than(0.02))),
    ("the center of the body of the ball is directly above the center of the rim of the hoop at a height of 10 cm", (),
     Positional(BALL_C, G("center", "rim", "hoop"), Side.TOP, Band.exactly(0.1), True)),
    ("the center of the gripper of the robot hovers 10 cm above the center of the body of the box", (),
     Positional(GRIP, BOX_C, Side.TOP, Band.exactly(0.1))),
    ("the center of the gripper of the robot keeps a safe distance from the body of the box", (),
     Remains(Clearance(GRIP, BOX, 0.03))),
    ("the center of the gripper of the robot is in the middle of the handle of the door", (),
     Coincide(GRIP, G("center", "handle", "door"))),
    ("the center of the gripper of the robot is pressing the center of the button of the box by 2 cm", (),
     Press(GRIP, G("center", "button", "box"), Band.exactly(0.02))),
]  # fmt: skip


@pytest.mark.parametrize(("description", "refs", "expected"), TABLE_FORMS, ids=[t[0][:70] for t in TABLE_FORMS])
def test_wide_description_parses_to_relation(description, refs, expected) -> None:
    assert parse_description(description, refs) == expected


@pytest.mark.parametrize(("description", "refs", "expected"), TABLE_FORMS, ids=[t[0][:70] for t in TABLE_FORMS])
def test_wide_describe_parses_back(description, refs, expected) -> None:
    """parse ∘ describe is the identity on the new relations."""
    assert parse_description(expected.describe()) == expected


_PTS = st.builds(
    G, st.sampled_from(["center", "area", "top point"]), st.sampled_from(["body", "handle", "rim"]),
    st.sampled_from(["box", "red block", "hoop", "cup"]),
)
_LEN = st.floats(0.001, 0.9, allow_nan=False)
_NEW = st.one_of(
    st.builds(Contact, _PTS, _PTS, st.booleans()),
    st.builds(Inside, _PTS, _PTS),
    st.builds(Clearance, _PTS, _PTS, _LEN),
    st.builds(Aligned, _PTS, _PTS, st.sampled_from(list(AlignAxis))),
    st.builds(Press, _PTS, _PTS, _LEN.map(Band.exactly)),
    st.builds(Return, _PTS),
)


@settings(max_examples=200, deadline=None)
@given(st.one_of(_NEW, _NEW.map(Remains)))
def test_parse_of_describe_is_identity_on_new_relations(rel) -> None:
    assert parse_description(rel.describe()) == rel


def test_refusals_still_list_the_supported_forms_with_the_new_ones() -> None:
    with pytest.raises(RelationError) as info:
        parse_description("the center of the body of the ball is pleasant")
    text = str(info.value)
    assert SUPPORTED_FORMS in text
    for form in ("in contact with", "inside", "avoids collision with", "aligned with", "returns to its initial position",
                 "presses", "within 3 cm of", "vertical axis"):
        assert form in text, form


def test_two_points_that_are_colinear_are_still_refused() -> None:
    """ "colinear" needs a line; only "aligned" has the two-point meaning."""
    with pytest.raises(RelationError, match="axis, normal or heading"):
        parse_description("the center of the body of the ball is colinear with the center of the body of the cup")


# --------------------------------------------------------------------------- name variants

@pytest.mark.parametrize(
    ("description", "refs", "expected"),
    [
        ("the center of the gripper of the robot is directly above the center of the red button by 8 cm",
         ("the center of the gripper of the robot", "the center of the red button of the button"),
         "the center of the red button of the button"),
        ("the center of the gripper of the robot is directly above the center of the button by 8 cm",
         ("the center of the gripper of the robot", "the center of the body of the red button"),
         "the center of the body of the red button"),
        ("the center of the gripper of the robot is directly above the center of the red button of the button by 8 cm",
         ("the center of the gripper of the robot", "the center of the body of the red button"),
         "the center of the body of the red button"),
        ("the center of the gripper of the robot is directly above the center of the top of the button by 8 cm",
         ("the center of the gripper of the robot", "the center of the top of the red button"),
         "the center of the top of the red button"),
    ],
)  # fmt: skip
def test_a_part_named_differently_in_the_description_resolves_to_the_tuple_reference(description, refs, expected) -> None:
    """A description's name for a part that shares words with a tuple reference (and names no
    other colour) is that tuple reference, so it has the tuple's cloud."""
    c = Constraint(ConstraintKind.SUBGOAL, tuple(parse_ref(r) for r in refs), description)
    rel = parse_relation(c)
    assert rel.b == parse_ref(expected)  # type: ignore[union-attr]


def test_a_different_colour_is_not_a_name_variant() -> None:
    c = Constraint(ConstraintKind.SUBGOAL, (parse_ref("the center of the body of the blue block"),),
                   "the center of the gripper of the robot is above the center of the body of the red block")
    assert parse_relation(c).b == parse_ref("the center of the body of the red block")  # type: ignore[union-attr]


# --------------------------------------------------------------------------- costs

R0 = so3_exp(np.array([0.2, -0.3, 0.1]))
T0 = np.array([0.1, -0.2, 0.4])
START = Pose(R0, T0)
BALL_OFFSET_G = np.array([0.0, 0.0, 0.05])
BALL = PartRef("body", "ball")
BOXP = PartRef("body", "box")
FACE = PartRef("surface", "box")
RIM = PartRef("rim", "hoop")
TABLEP = PartRef("surface", "table")
CRATE_FACE = PartRef("front panel", "crate")
BOX_CENTER = np.array([0.5, 0.3, 0.1])
RING_CENTER = np.array([-0.3, 0.4, 0.3])
EX, EY, UP = np.eye(3)


def _grid(c: np.ndarray, half: np.ndarray, n: int = 5) -> np.ndarray:
    axes = [np.linspace(-h, h, n) for h in half]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + c


def _ring(c: np.ndarray, r: float, n: int = 48) -> np.ndarray:
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack([r * np.cos(th), r * np.sin(th), np.zeros(n)], axis=1) + c


CLOUDS = PartClouds(
    {
        BALL: _grid(R0 @ BALL_OFFSET_G + T0, np.array([0.02, 0.02, 0.02])),
        BOXP: _grid(BOX_CENTER, np.array([0.05, 0.05, 0.05])),
        # the box's front face, towards the robot (−y): its PCA normal's sign rule says +y (in)
        FACE: _grid(np.array([0.5, 0.25, 0.1]), np.array([0.05, 0.0, 0.05])),
        RIM: _ring(RING_CENTER, 0.1),
        TABLEP: _grid(np.zeros(3), np.array([0.5, 0.4, 0.0])),
        # a single-part object: only free space (the gripper, at −y) says which side is out
        CRATE_FACE: _grid(np.array([-0.4, 0.2, 0.1]), np.array([0.05, 0.0, 0.05])),
    }
)
FACE_C = np.array([0.5, 0.25, 0.1])
TOP_C = BOX_CENTER + 0.05 * UP


def _x(t: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    return np.concatenate([t, np.zeros(3) if w is None else w])


def _ball_at(p: np.ndarray) -> np.ndarray:
    return _x(p - R0 @ BALL_OFFSET_G)


def _press_target(d: float) -> np.ndarray:
    u = (BOX_CENTER - T0) / np.linalg.norm(BOX_CENTER - T0)
    return _x(BOX_CENTER + d * u)


BALL_D = "the center of the body of the ball"
GRIP_D = "the center of the gripper of the robot"

# (description, grasped, satisfying x, violating x)
CASES: list[tuple[str, PartRef | None, np.ndarray, np.ndarray]] = [
    (f"{GRIP_D} is in contact with the body of the box", None, _x(TOP_C + 0.01 * UP), _x(TOP_C + 0.1 * UP)),
    (f"{BALL_D} touches the body of the box", BALL, _ball_at(BOX_CENTER + 0.06 * EX), _ball_at(BOX_CENTER)),
    (f"{BALL_D} rests on the body of the box", BALL, _ball_at(TOP_C + np.array([0.02, 0.01, 0.02])),
     _ball_at(TOP_C + np.array([0.12, 0.0, 0.02]))),
    (f"{BALL_D} rests on the body of the box", BALL, _ball_at(TOP_C + 0.02 * UP), _ball_at(TOP_C + 0.1 * UP)),
    (f"{BALL_D} rests on the surface of the table", BALL, _ball_at(np.array([0.3, 0.1, 0.02])),
     _ball_at(np.array([0.3, 0.1, 0.1]))),
    (f"{BALL_D} is inside the body of the box", BALL, _ball_at(BOX_CENTER + 0.02 * UP), _ball_at(BOX_CENTER + 0.2 * UP)),
    (f"{BALL_D} is inside the rim of the hoop", BALL, _ball_at(RING_CENTER + np.array([0.03, 0.0, 0.01])),
     _ball_at(RING_CENTER + 0.2 * EX)),
    (f"{BALL_D} is inside the rim of the hoop", BALL, _ball_at(RING_CENTER), _ball_at(RING_CENTER + 0.1 * UP)),
    (f"{GRIP_D} avoids collision with the body of the box", None, _x(TOP_C + 0.05 * UP), _x(TOP_C + 0.01 * UP)),
    (f"{GRIP_D} avoids collision with the body of the box", None, _x(TOP_C + 0.05 * UP), _x(BOX_CENTER)),
    (f"{BALL_D} does not touch the surface of the table", BALL, _ball_at(np.array([0.0, 0.0, 0.1])),
     _ball_at(np.array([0.0, 0.0, 0.01]))),
    (f"{GRIP_D} is clear of the body of the box by at least 10 cm", None, _x(TOP_C + 0.12 * UP), _x(TOP_C + 0.05 * UP)),
    (f"{BALL_D} is aligned with the center of the body of the box", BALL, _ball_at(BOX_CENTER + 0.3 * UP),
     _ball_at(BOX_CENTER + 0.3 * UP + 0.03 * EX)),
    (f"{BALL_D} is aligned with the center of the body of the box along the x axis", BALL,
     _ball_at(BOX_CENTER + 0.2 * EX), _ball_at(BOX_CENTER + 0.2 * EX + 0.03 * EY)),
    (f"{BALL_D} is level with the center of the body of the box", BALL, _ball_at(BOX_CENTER + 0.3 * EX + 0.2 * EY),
     _ball_at(BOX_CENTER + 0.05 * UP)),
    (f"{GRIP_D} presses the center of the body of the box by 2 cm", None, _press_target(0.02), _press_target(0.0)),
    (f"{GRIP_D} returns to its initial position", None, _x(T0), _x(T0 + 0.05 * UP)),
    (f"{BALL_D} returns to its initial position", BALL, _x(T0), _x(T0 + 0.05 * EX)),
    (f"{BALL_D} is at a height of 20 cm above the surface of the table", BALL, _ball_at(np.array([0.1, 0.2, 0.2])),
     _ball_at(np.array([0.1, 0.2, 0.1]))),
    (f"{BALL_D} is within 3 cm of the center of the body of the box", BALL, _ball_at(BOX_CENTER + 0.02 * EX),
     _ball_at(BOX_CENTER + 0.05 * EX)),
    (f"{BALL_D} is near the center of the body of the box", BALL, _ball_at(BOX_CENTER + 0.03 * EY),
     _ball_at(BOX_CENTER + 0.1 * EY)),
    (f"{BALL_D} is around the center of the body of the box by 0 cm", BALL, _ball_at(BOX_CENTER),
     _ball_at(BOX_CENTER + 0.03 * EX)),
    (f"{BALL_D} is above the center of the body of the box by 2-5 cm", BALL, _ball_at(BOX_CENTER + 0.03 * UP),
     _ball_at(BOX_CENTER + 0.07 * UP)),
    (f"{BALL_D} is colinear with the vertical axis of the box by 10 cm", BALL, _ball_at(BOX_CENTER + 0.1 * UP),
     _ball_at(BOX_CENTER - 0.1 * UP)),
    (f"{GRIP_D} is colinear with the normal of the surface of the box by 10 cm", None, _x(FACE_C - 0.1 * EY),
     _x(FACE_C + 0.1 * EY)),
    (f"{GRIP_D} is colinear with the normal of the front panel of the crate by 10 cm", None,
     _x(np.array([-0.4, 0.1, 0.1])), _x(np.array([-0.4, 0.3, 0.1]))),
    (f"{BALL_D} is colinear with the top surface of the box by 5 cm", BALL, _ball_at(TOP_C + 0.05 * UP),
     _ball_at(TOP_C - 0.05 * UP)),
    ("lift the ball by 10 cm", BALL, _x(T0 + 0.1 * UP), _x(T0)),
    ("the center of the body of the box is inside the rim of the hoop", RIM,
     _x(T0 + BOX_CENTER - RING_CENTER), _x(T0)),
]  # fmt: skip


def _stage(*descs: str) -> Stage:
    return Stage("test", StageKind.MOVE, None, tuple(Constraint(ConstraintKind.SUBGOAL, (), d) for d in descs), ())


def _term(desc: str, grasped: PartRef | None):  # type: ignore[no-untyped-def]
    cs = compile_stage(_stage(desc), CLOUDS, START, grasped)
    assert len(cs.subgoal) == 1
    return cs.subgoal[0]


@pytest.mark.parametrize("i", range(len(CASES)), ids=[f"{k}-{c[0][:60]}" for k, c in enumerate(CASES)])
def test_cost_is_zero_when_satisfied_and_positive_when_violated(i: int) -> None:
    desc, grasped, good, bad = CASES[i]
    term = _term(desc, grasped)
    assert term.value(good) < 1e-9, term.value(good)
    assert term.value(bad) > term.tolerance, term.value(bad)


ANGLES = st.floats(-2.5, 2.5)
POS = st.floats(-0.6, 0.6)


@settings(max_examples=40, deadline=None)
@given(st.tuples(POS, POS, POS, ANGLES, ANGLES, ANGLES), st.sampled_from([BALL, RIM, None]))
def test_gradients_match_central_finite_differences(xs, grasped) -> None:
    """∂c/∂x (translation and rotation) equals central differences at random poses."""
    descs = [d for d, g, _, _ in CASES if g in (grasped, None)]
    cs = compile_stage(_stage(*descs), CLOUDS, START, grasped)
    x = np.array(xs) + np.concatenate([T0, np.zeros(3)])
    h = 1e-6
    for term in cs.terms:
        c, g = term.value_and_grad(x)
        assert c >= 0.0
        fd = np.array([(term.value(x + h * e) - term.value(x - h * e)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(g, fd, atol=2e-5, rtol=1e-4, err_msg=term.name)


def test_return_goes_to_the_home_pose_when_given() -> None:
    """ "The gripper returns to its initial position" is the episode's home pose when the
    compiler is given one, else the stage start."""
    home = Pose(np.eye(3), np.array([0.0, 0.6, 0.2]))
    cs = compile_stage(_stage(f"{GRIP_D} returns to its initial position"), CLOUDS, START, None, home=home)
    term = cs.subgoal[0]
    assert term.value(_x(home.translation)) < 1e-12 < term.tolerance < term.value(_x(T0))


def test_the_hover_point_on_a_surface_normal_is_outside_its_object() -> None:
    """The box's front face faces the robot (−y); its PCA normal's sign rule points into the
    box (+y); the compiled normal points out, so "by 10 cm" is 10 cm in front of the face."""
    term = _term(f"{GRIP_D} is colinear with the normal of the surface of the box by 10 cm", None)
    out = FACE_C - 0.1 * EY
    assert term.value(_x(out)) < 1e-9
    assert np.linalg.norm(out - BOX_CENTER) > np.linalg.norm(FACE_C - BOX_CENTER)


def test_a_press_starting_on_its_target_goes_along_the_approach() -> None:
    clouds = PartClouds({PartRef("button", "box"): _grid(T0, np.array([0.01, 0.01, 0.01]))})
    st_ = _stage(f"{GRIP_D} presses the center of the button of the box by 2 cm")
    term = compile_stage(st_, clouds, START, None).subgoal[0]
    assert term.value(_x(T0 + 0.02 * R0[:, 2])) < 1e-9 < term.tolerance < term.value(_x(T0))


def test_world_direction_needs_no_cloud_for_an_angle() -> None:
    """ "parallel to the vertical axis of the table" is +z even when no table was perceived."""
    st_ = _stage("the heading direction of the gripper approach of the robot is parallel to the vertical axis of the table")
    term = compile_stage(st_, CLOUDS, START, None).subgoal[0]
    w_up = -np.array(__import__("geomanip.geometry.pose", fromlist=["so3_log"]).so3_log(R0))
    assert term.value(_x(T0, w_up)) < 1e-9 < term.tolerance < term.value(_x(T0))


# --------------------------------------------------------------------------- region functions

_O = st.tuples(*[st.floats(-0.3, 0.3) for _ in range(3)])
_H = st.tuples(*[st.floats(0.0, 0.1) for _ in range(3)])


@settings(max_examples=200, deadline=None)
@given(_O, _H)
def test_box_signed_distance_is_negative_inside_positive_outside_and_its_gradient_is_exact(o, half) -> None:
    sd, g = box_signed_distance(o, half)
    inside = all(abs(o[i]) < half[i] for i in range(3))
    outside = any(abs(o[i]) > half[i] for i in range(3))
    if inside:
        assert sd < 0
    if outside:
        assert sd > 0
        # outside, it is the Euclidean distance to the nearest box point
        nearest = np.clip(np.array(o), -np.array(half), np.array(half))
        assert sd == pytest.approx(float(np.linalg.norm(np.array(o) - nearest)), abs=1e-12)
    h = 1e-7
    q = np.sort(np.abs(np.abs(np.array(o)) - np.array(half)))
    if q[0] > 1e-5 and min(abs(c) for c in o) > 1e-5 and (q[1] - q[0]) > 1e-5:  # away from kinks
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            fd = (box_signed_distance(tuple(np.array(o) + e), half)[0] - box_signed_distance(tuple(np.array(o) - e), half)[0]) / (2 * h)
            assert g[i] == pytest.approx(fd, abs=1e-5)


@settings(max_examples=100, deadline=None)
@given(_O, _O, st.sampled_from(["contact", "rest", "disk", "plane"]))
def test_region_residual_gradients_match_finite_differences(p, c, which) -> None:
    """Each region residual's gradient with respect to every world vector (points and the
    disk's or plane's normal) equals central differences; the cost is never negative."""
    half = (0.05, 0.04, 0.03)
    n = tuple(np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9]))
    fn, world = {
        "contact": (contact_fn(np.array(half)), [p, c]),
        "rest": (rest_on_fn(np.array(half)), [p, c]),
        "disk": (inside_disk_fn(0.08), [p, c, n]),
        "plane": (plane_offset_fn(Band.more_than(0.03)), [p, c, n]),
    }[which]
    cost, grads = fn(world)
    assert cost >= 0.0
    h = 1e-7
    for k in range(len(world)):
        for i in range(3):
            up = [list(v) for v in world]
            dn = [list(v) for v in world]
            up[k][i] += h
            dn[k][i] -= h
            fd = (fn([tuple(v) for v in up])[0] - fn([tuple(v) for v in dn])[0]) / (2 * h)
            if which in ("contact",):  # the box distance has kinks on its medial planes
                o = np.array(p) - np.array(c)
                q = np.sort(np.abs(np.abs(o) - np.array(half)))
                if q[1] - q[0] < 1e-5 or np.min(np.abs(o)) < 1e-5:
                    continue
            if which == "rest":  # hinges have kinks on the box's side faces and the band's ends
                o = np.array(p) - np.array(c)
                ends = (half[2], half[2] + REST_HEIGHT_M)
                if np.min(np.abs(np.abs(o[:2]) - np.array(half[:2]))) < 1e-5 or \
                        min(abs(o[2] - e) for e in ends) < 1e-5:
                    continue
            assert grads[k][i] == pytest.approx(fd, abs=2e-5), (which, k, i)


def test_inside_disk_is_zero_at_the_centre_and_grows_outside_the_rim() -> None:
    fn = inside_disk_fn(0.1)
    c, n = (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    assert fn([(0.0, 0.0, 0.0), c, n])[0] == 0.0
    assert fn([(0.05, 0.0, 0.02), c, n])[0] == 0.0
    assert fn([(0.2, 0.0, 0.0), c, n])[0] > 0.09
    assert fn([(0.0, 0.0, 0.1), c, n])[0] > 0.06
    assert math.isfinite(fn([(1e-12, 0.0, 0.0), c, n])[0])


def test_features_of_the_fixture_are_what_the_cases_assume() -> None:
    np.testing.assert_allclose(center(CLOUDS.get(BOXP)), BOX_CENTER, atol=1e-12)
    np.testing.assert_allclose(center(CLOUDS.get(RIM)), RING_CENTER, atol=1e-12)


_SALAD = (
    "the", "of", "center", "body", "box", "ball", "hoop", "rim", "robot", "gripper", "is", "in", "inside",
    "within", "into", "touches", "touching", "contact", "with", "rests", "on", "top", "surface", "aligned",
    "vertically", "horizontally", "along", "x", "z", "axis", "vertical", "clear", "avoids", "collision",
    "does", "not", "touch", "presses", "pushes", "pressed", "by", "2", "cm", "0", "-", "5", "to", "between",
    "and", "returns", "initial", "position", "back", "where", "it", "started", "height", "a", "at", "above",
    "near", "close", "next", "level", "flush", "same", "as", "centered", "lift", "raised", "lowered",
    "approaches", "faces", "points", "toward", "safe", "distance", "from", "put", "middle", "remains",
)  # fmt: skip


@settings(max_examples=400, deadline=None)
@given(st.lists(st.sampled_from(_SALAD), min_size=0, max_size=18).map(" ".join))
def test_the_wide_parser_fails_only_with_relation_errors(text) -> None:
    """Any word salad of the new vocabulary parses to a relation that prints and reads back
    as itself, or raises RelationError (never another exception)."""
    try:
        rel = parse_description(text)
    except RelationError:
        return
    assert rel.describe()
