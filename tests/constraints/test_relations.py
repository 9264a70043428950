"""Descriptions → typed relations: a table (every appendix example), round trips, errors."""

from __future__ import annotations

import math

import pytest

from geomanip.constraints.relation_types import (
    AngleKind,
    Angular,
    Coincide,
    Colinear,
    Distance,
    Intersect,
    Move,
    Orbit,
    Positional,
    Remains,
    Rotate,
)
from geomanip.constraints.relations import (
    GRIPPER_CENTER,
    SUPPORTED_FORMS,
    parse_description,
    parse_relation,
    resolve_ref,
)
from geomanip.constraints.units import Band, Dimension
from geomanip.errors import RelationError
from geomanip.geometry.features import Side
from geomanip.program.ir import Constraint, ConstraintKind, GeometricRef

G = GeometricRef
PAR, PERP = AngleKind.PARALLEL, AngleKind.PERPENDICULAR
APPROACH = G("heading direction", "gripper approach", "robot")
BINORMAL = G("heading direction", "gripper binormal", "robot")
GRIPPER_HEADING = G("heading direction", "gripper", "robot")
TABLE_PLANE = G("plane", "surface", "table")
DEG = math.pi / 180.0

# (description, the tuple's refs, expected relation). The first block is every constraint
# description in the paper's appendix examples (prompts, examples and cost-code docstrings),
# copied verbatim, typos included.
TABLE: list[tuple[str, tuple[GeometricRef, ...], object]] = [
    # pouring tea
    (
        "the heading direction of the gripper approach of the robot is parallel to the plane of the surface of the table",
        (APPROACH, TABLE_PLANE),
        Angular(PAR, APPROACH, TABLE_PLANE),
    ),
    (
        "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the teapot",
        (BINORMAL, G("heading direction", "handle", "teapot")),
        Angular(PERP, BINORMAL, G("heading direction", "handle", "teapot")),
    ),
    (
        "the center of the teapot spout of the teapot is directly above the center of the cup opening of the cup around 20 centimeters",
        (G("center", "teapot spout", "teapot"), G("center", "cup opening", "cup")),
        Positional(G("center", "teapot spout", "teapot"), G("center", "cup opening", "cup"), Side.TOP, Band.around(0.2), True),
    ),
    (
        "the area of the handle of the teapot rotates around the normal of the handle of the teapot by 30 degress",
        (G("area", "handle", "teapot"), G("normal", "handle", "teapot")),
        Rotate(G("area", "handle", "teapot"), G("normal", "handle", "teapot"), 30 * DEG),
    ),
    (
        "the center of the teapot spout of the teapot is above the surface of the table by 10cm",
        (G("area", "surface", "table"), G("center", "cup opening", "cup")),
        Positional(G("center", "teapot spout", "teapot"), G("area", "surface", "table"), Side.TOP, Band.exactly(0.1)),
    ),
    (
        "the distance between the center of the body of the teapot and the center of the body of the cup is around 20cm",
        (G("center", "body", "teapot"), G("center", "body", "cup")),
        Distance(G("center", "body", "teapot"), G("center", "body", "cup"), Band.around(0.2)),
    ),
    (
        "the surface of the table is parallel to the plane of the cup opening of the cup",
        (G("area", "surface", "table"), G("plane", "cup opening", "cup")),
        Angular(PAR, G("area", "surface", "table"), G("plane", "cup opening", "cup")),
    ),
    # red block on blue block
    (
        "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table",
        (APPROACH, TABLE_PLANE),
        Angular(PAR, APPROACH, G("normal", "surface", "table")),
    ),
    (
        "the center of the red block is directly above the center of the blue block around 20 centimeters",
        (G("center", "body", "red block"), G("center", "body", "blue block")),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.TOP, Band.around(0.2), True),
    ),
    # door
    (
        "the heading direction of the gripper approach of the robot is parallel to the normal of the door of the fridge",
        (APPROACH, G("plane", "door", "fridge")),
        Angular(PAR, APPROACH, G("normal", "door", "fridge")),
    ),
    (
        "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the fridge",
        (BINORMAL, G("heading direction", "handle", "fridge")),
        Angular(PERP, BINORMAL, G("heading direction", "handle", "fridge")),
    ),
    (
        "the plane of the surface of the door rotates around the axis of the hinge of the door by 90 degree",
        (G("plane", "surface", "door"), G("axis", "hinge", "door")),
        Rotate(G("plane", "surface", "door"), G("axis", "hinge", "door"), 90 * DEG),
    ),
    (
        "the distance between the center of the handle of the robot and the hinge of the body of the door remains unchanged",
        (G("center", "handle", "door"), G("axis", "hinge", "door")),
        Remains(Distance(G("center", "handle", "door"), G("axis", "hinge", "door"), None)),
    ),
    # cucumber
    (
        "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the kitchen knife",
        (BINORMAL, G("heading direction", "handle", "kitchen knife")),
        Angular(PERP, BINORMAL, G("heading direction", "handle", "kitchen knife")),
    ),
    (
        "the center of the blade of the kitchen knife is directly above the center of the body of the cucumber by 20 cm",
        (G("center", "blade", "kitchen knife"), G("center", "body", "cucumber")),
        Positional(G("center", "blade", "kitchen knife"), G("center", "body", "cucumber"), Side.TOP, Band.exactly(0.2), True),
    ),
    (
        "the axis of the cucumber is perpendicular to the plane of the blade of the knife",
        (G("axis", "body", "cucumber"), G("plane", "blade", "knife")),
        Angular(PERP, G("axis", "body", "cucumber"), G("plane", "blade", "knife")),
    ),
    (
        "the heading direction of the blade of the knife is parallel to the plane of the surface of the table",
        (G("heading direction", "blade", "knife"), TABLE_PLANE),
        Angular(PAR, G("heading direction", "blade", "knife"), TABLE_PLANE),
    ),
    (
        "the axis of the cucumber remains perpendicular to the plane of the blade of the knife",
        (G("axis", "body", "cucumer"), G("plane", "blade", "knife")),
        Remains(Angular(PERP, G("axis", "body", "cucumber"), G("plane", "blade", "knife"))),
    ),
    (
        "the heading direction of the blade of the knife remains parallel to the plane of the surface of the table",
        (G("heading direction", "blade", "knife"), TABLE_PLANE),
        Remains(Angular(PAR, G("heading direction", "blade", "knife"), TABLE_PLANE)),
    ),
    (
        "the area of the blade of the kitchen knife is above the area of the surface of the table by 1 cm",
        (G("center", "blade", "kitchen knife"), G("center", "surface", "table")),
        Positional(G("center", "blade", "kitchen knife"), G("center", "surface", "table"), Side.TOP, Band.exactly(0.01)),
    ),
    # drawer
    (
        "the heading direction of the gripper of the robot is parallel to the normal of the front door of the drawer",
        (GRIPPER_HEADING, G("plane", "front face", "drawer")),
        Angular(PAR, GRIPPER_HEADING, G("normal", "front face", "drawer")),
    ),
    (
        "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the drawer",
        (BINORMAL, G("heading direction", "handle", "drawer")),
        Angular(PERP, BINORMAL, G("heading direction", "handle", "drawer")),
    ),
    (
        "the center of the handle of the drawer move backwards the center of the body of the drawer by around 30 cm",
        (G("center", "handle", "drawer"), G("center", "body", "drawer")),
        Move(G("center", "handle", "drawer"), G("center", "body", "drawer"), False, Band.around(0.3)),
    ),
    # button
    (
        "the heading direction of the gripper approach of the robot colinear with the center of the body of the button",
        (G("heading direction", "robot approach", "robot"), G("center", "body", "button")),
        Colinear(APPROACH, G("center", "body", "button")),
    ),
    (
        "the heading direction of the gripper of the robot remains parallel to the normal of the surface of the button",
        (GRIPPER_HEADING, G("plane", "surface", "button")),
        Remains(Angular(PAR, GRIPPER_HEADING, G("normal", "surface", "button"))),
    ),
    (
        "the center of the gripper of the robot reaches the center of the body of the button",
        (G("center", "gripper", "robot"), G("center", "body", "button")),
        Coincide(G("center", "gripper", "robot"), G("center", "body", "button")),
    ),
    # orbiting (letters as objects)
    (
        "the center of A orbit the center of B by 30 degrees",
        (G("center", "body", "a"), G("center", "body", "b")),
        Orbit(G("center", "body", "a"), G("center", "body", "b"), 30 * DEG),
    ),
    # cost-function docstrings of the appendix
    (
        "the axis of the body of the cucumber is perpendicular to the plane of the blade of the kitchen knife",
        (),
        Angular(PERP, G("axis", "body", "cucumber"), G("plane", "blade", "kitchen knife")),
    ),
    (
        "the center of the body of the cucumber is directly above the center of the body of the kitchen knife by 10cm",
        (),
        Positional(G("center", "body", "cucumber"), G("center", "body", "kitchen knife"), Side.TOP, Band.exactly(0.1), True),
    ),
    (
        "the plane of the surface of the door rotate around the axis of the hinge of the door by 60 degrees",
        (),
        Rotate(G("plane", "surface", "door"), G("axis", "hinge", "door"), 60 * DEG),
    ),
    # --- beyond the appendix
    (
        "the distance between the center of the body of the spoon and the center of the body of the cup remains 5 cm",
        (),
        Remains(Distance(G("center", "body", "spoon"), G("center", "body", "cup"), Band.exactly(0.05))),
    ),
    (
        "rotate the door about its hinge by 60°",
        (G("plane", "surface", "door"), G("axis", "hinge", "door")),
        Rotate(G("area", "body", "door"), G("axis", "hinge", "door"), 60 * DEG),
    ),
    (
        "the center of the body of the ball is above its initial position by 20 cm",
        (),
        Positional(G("center", "body", "ball"), G("center", "body", "ball"), Side.TOP, Band.exactly(0.2), False, True),
    ),
    (
        "the center of the body of the ball is directly above its initial position by 20 centimetres",
        (),
        Positional(G("center", "body", "ball"), G("center", "body", "ball"), Side.TOP, Band.exactly(0.2), True, True),
    ),
    (
        "move away from the center of the body of the cup by 30 cm",
        (G("center", "body", "mug"), G("center", "body", "cup")),
        Move(G("center", "body", "mug"), G("center", "body", "cup"), False, Band.exactly(0.3)),
    ),
    (
        "the center of the body of the mug moves towards the center of the body of the cup by 5 cm",
        (),
        Move(G("center", "body", "mug"), G("center", "body", "cup"), True, Band.exactly(0.05)),
    ),
    (
        "the center of the body of the mug moves backwards from the center of the body of the cup by around 30 cm",
        (),
        Move(G("center", "body", "mug"), G("center", "body", "cup"), False, Band.around(0.3)),
    ),
    (
        "the center of the body of the red block is to the left of the center of the body of the blue block by 10 cm",
        (),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.LEFT, Band.exactly(0.1)),
    ),
    (
        "the center of the body of the red block is directly to the right of the center of the body of the blue block by between 10 and 20 cm",
        (),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.RIGHT, Band.between(0.1, 0.2), True),
    ),
    (
        "the center of the body of the red block is in front of the center of the body of the blue block 10 cm to 20 cm",
        (),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.FRONT, Band.between(0.1, 0.2)),
    ),
    (
        "the center of the body of the red block is behind the center of the body of the blue block by more than 5 cm",
        (),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.BACK, Band.more_than(0.05)),
    ),
    (
        "the center of the body of the red block is below the center of the body of the blue block",
        (),
        Positional(G("center", "body", "red block"), G("center", "body", "blue block"), Side.BOTTOM, None),
    ),
    (
        "the center of the body of the ball is less than 30 mm from the center of the body of the cup",
        (),
        Distance(G("center", "body", "ball"), G("center", "body", "cup"), Band.less_than(0.03)),
    ),
    (
        "the center of the body of the ball is more than 10 cm away from the center of the body of the cup",
        (),
        Distance(G("center", "body", "ball"), G("center", "body", "cup"), Band.more_than(0.1)),
    ),
    (
        "the distance between the center of the body of the ball and the center of the rim of the hoop is between 10 and 20 cm",
        (),
        Distance(G("center", "body", "ball"), G("center", "rim", "hoop"), Band.between(0.1, 0.2)),
    ),
    (
        "the center of the body of the pen is colinear with the normal of the opening of the cup by 10 cm",
        (),
        Colinear(G("normal", "opening", "cup"), G("center", "body", "pen"), Band.exactly(0.1)),
    ),
    (
        "the center of the tip of the pen intersects the plane of the opening of the cup",
        (),
        Intersect(G("center", "tip", "pen"), G("plane", "opening", "cup")),
    ),
    (
        "the center of the gripper of the robot coincides with the center of the handle of the door",
        (),
        Coincide(G("center", "gripper", "robot"), G("center", "handle", "door")),
    ),
    (
        "the center of the body of the ball touches the surface of the table",
        (),
        Coincide(G("center", "body", "ball"), G("area", "surface", "table")),
    ),
    (
        "the center of the gripper of the robot is at the center of the handle of the mug",
        (),
        Coincide(G("center", "gripper", "robot"), G("center", "handle", "mug")),
    ),
    (
        "the axis of the body of the pen is vertical",
        (),
        Angular(PAR, G("axis", "body", "pen"), None),
    ),
    (
        "the heading direction of the blade of the knife remains horizontal",
        (),
        Remains(Angular(PERP, G("heading direction", "blade", "knife"), None)),
    ),
    (
        "the area of the handle of the teapot rotates clockwise around the normal of the handle of the teapot by 0.5 rad",
        (),
        Rotate(G("area", "handle", "teapot"), G("normal", "handle", "teapot"), -0.5),
    ),
    (
        "orbit the center of the body of the cup by 30 degrees",
        (G("center", "body", "spoon"), G("center", "body", "cup")),
        Orbit(G("center", "body", "spoon"), G("center", "body", "cup"), 30 * DEG),
    ),
    (
        "the center of the body of the ball moves up by 10 cm",
        (),
        Positional(G("center", "body", "ball"), G("center", "body", "ball"), Side.TOP, Band.exactly(0.1), True, True),
    ),
    (
        "The Center of the Body of the Ball is Directly Above the Center of the Rim of the Hoop by 0.1.",
        (),
        Positional(G("center", "body", "ball"), G("center", "rim", "hoop"), Side.TOP, Band.exactly(0.1), True),
    ),
    (
        "the center of the body of the ball moves to the left of the center of the body of the cup by 10 cm",
        (),
        Positional(G("center", "body", "ball"), G("center", "body", "cup"), Side.LEFT, Band.exactly(0.1)),
    ),
    (
        "the center of the body of the ball moves to the center of the rim of the hoop",
        (),
        Coincide(G("center", "body", "ball"), G("center", "rim", "hoop")),
    ),
    (
        "the center of the body of the ball moves left by 10 cm",
        (),
        Positional(G("center", "body", "ball"), G("center", "body", "ball"), Side.LEFT, Band.exactly(0.1), True, True),
    ),
    (
        "the axis of the body of the pen is parallel to the axis of the body of the holder",
        (),
        Angular(PAR, G("axis", "body", "pen"), G("axis", "body", "holder")),
    ),
]


@pytest.mark.parametrize(("description", "refs", "expected"), TABLE, ids=[t[0][:60] for t in TABLE])
def test_description_parses_to_relation(description, refs, expected) -> None:
    assert parse_description(description, refs) == expected


def test_table_is_big_enough() -> None:
    assert len(TABLE) >= 40


def test_parse_relation_uses_the_tuple_refs() -> None:
    c = Constraint(
        ConstraintKind.PATH,
        (G("center", "handle", "door"), G("axis", "hinge", "door")),
        "the distance between the center of the handle of the robot and the hinge of the body of the door remains unchanged",
    )
    assert parse_relation(c) == Remains(Distance(G("center", "handle", "door"), G("axis", "hinge", "door"), None))


NAMED = [(d, r, e) for d, r, e in TABLE if "of the a " not in e.describe() and "of the b" not in e.describe()]


@pytest.mark.parametrize(("description", "refs", "expected"), NAMED, ids=[t[0][:60] for t in NAMED])
def test_describe_parses_back(description, refs, expected) -> None:
    """parse ∘ describe is the identity on relations."""
    assert parse_description(expected.describe()) == expected


def test_missing_subject_defaults_to_the_gripper() -> None:
    rel = parse_description("move towards the center of the handle of the door by 5 cm")
    assert rel == Move(GRIPPER_CENTER, G("center", "handle", "door"), True, Band.exactly(0.05))


def test_resolve_keeps_unmatched_refs_and_robot_parts() -> None:
    r = G("center", "spout", "teapot")
    assert resolve_ref(r, (G("center", "body", "cup"),)) == r
    assert resolve_ref(APPROACH, (G("heading direction", "robot approach", "robot"),)) == APPROACH


@pytest.mark.parametrize(
    ("description", "match"),
    [
        ("the center of the body of the ball is pleasant", "no relation keyword"),
        ("the distance between the center of A and the center of B remains x cm", "quantity"),
        ("the area of the handle of the teapot rotates around the normal of the handle of the teapot", "angle"),
        ("the center of the body of the ball is above the center of the body of the cup by 10", "no unit"),
        ("the center of the body of the ball is colinear with the center of the body of the cup", "axis, normal or heading"),
        ("the center of the body of the ball rotates by 30 degrees", "axis"),
        (
            "the center of the body of the ball is directly above the center of the body of the cup by 10 cm and the axis of the body of the ball is vertical",
            "one relation per constraint",
        ),
    ],
)
def test_unsupported_descriptions_raise_with_the_supported_list(description, match) -> None:
    with pytest.raises(RelationError, match=match) as info:
        parse_description(description)
    assert SUPPORTED_FORMS in str(info.value)
    assert description.lower().rstrip(".") in str(info.value).lower()


def test_angles_are_radians_and_lengths_metres() -> None:
    rel = parse_description("the center of the body of the ball orbits the center of the body of the cup by 1.5 rad")
    assert isinstance(rel, Orbit) and rel.angle_rad == pytest.approx(1.5)
    rel2 = parse_description("the center of the body of the ball is above the center of the body of the cup by 25 mm")
    assert isinstance(rel2, Positional) and rel2.band == Band.exactly(0.025, Dimension.LENGTH)


# --- property: parse ∘ describe is the identity on generated relations

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_OBJECTS = ("teapot", "cup", "red block", "kitchen knife", "door", "hoop")
_PARTS = ("handle", "body", "rim", "blade", "teapot spout", "cup opening")
_POINT_GEOMS = ("center", "area", "left edge", "top point")
_DIR_GEOMS = ("axis", "heading direction", "normal", "binormal", "plane")

point_refs = st.builds(G, st.sampled_from(_POINT_GEOMS), st.sampled_from(_PARTS), st.sampled_from(_OBJECTS))
dir_refs = st.builds(G, st.sampled_from(_DIR_GEOMS), st.sampled_from(_PARTS), st.sampled_from(_OBJECTS))
robot_dirs = st.sampled_from([APPROACH, BINORMAL])
any_refs = st.one_of(point_refs, dir_refs)
lengths = st.floats(0.001, 0.9, allow_nan=False)
angles = st.floats(-3.0, 3.0, allow_nan=False).filter(lambda a: abs(a) > 1e-6)


@st.composite
def bands(draw):  # type: ignore[no-untyped-def]
    kind = draw(st.sampled_from(["exactly", "around", "more", "less", "between"]))
    a = draw(lengths)
    if kind == "exactly":
        return Band.exactly(a)
    if kind == "around":
        return Band.around(a)
    if kind == "more":
        return Band.more_than(a)
    if kind == "less":
        return Band.less_than(a)
    b = draw(lengths.filter(lambda b: b != a))
    return Band.between(a, b)


relations = st.one_of(
    st.builds(Angular, st.sampled_from([PAR, PERP]), st.one_of(dir_refs, robot_dirs), st.one_of(dir_refs, st.none())),
    st.builds(Positional, point_refs, point_refs, st.sampled_from(list(Side)), st.one_of(bands(), st.none()), st.booleans()),
    st.builds(
        lambda a, s, b, d: Positional(a, a, s, b, d, True),
        point_refs, st.sampled_from(list(Side)), st.one_of(bands(), st.none()), st.booleans(),
    ),
    st.builds(Distance, point_refs, any_refs, st.one_of(bands(), st.none())),
    st.builds(Colinear, st.one_of(dir_refs, robot_dirs), point_refs, st.one_of(bands(), st.none())),
    st.builds(Coincide, point_refs, any_refs),
    st.builds(Intersect, point_refs, any_refs),
    st.builds(Rotate, any_refs, dir_refs, angles),
    st.builds(Orbit, point_refs, any_refs, angles),
    st.builds(Move, point_refs, point_refs, st.booleans(), st.one_of(bands(), st.none())),
)


@settings(max_examples=300, deadline=None)
@given(st.one_of(relations, relations.map(Remains)))
def test_parse_of_describe_is_identity(rel) -> None:
    assert parse_description(rel.describe()) == rel


_WORDS = (
    "the", "of", "center", "axis", "normal", "plane", "handle", "cup", "teapot", "robot", "gripper",
    "approach", "is", "directly", "above", "below", "to", "left", "right", "in", "front", "behind",
    "by", "around", "10", "cm", "0.1", "30", "degrees", "between", "and", "more", "than", "parallel",
    "perpendicular", "colinear", "with", "reaches", "rotates", "orbits", "moves", "towards", "away",
    "from", "distance", "remains", "unchanged", "its", "initial", "position", "intersects", "up", "a",
    "vertical", "at", "°", "-", "x",
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(_WORDS), min_size=0, max_size=16).map(" ".join))
def test_parser_fails_only_with_relation_errors(text) -> None:
    """Any word salad either parses or raises RelationError (never another exception)."""
    try:
        rel = parse_description(text)
    except RelationError:
        return
    assert rel.describe()


def test_a_verb_left_on_the_object_still_resolves_to_the_tuple_reference() -> None:
    """ "… of the basketball hovers at 10 cm over …" names the tuple's basketball, not an
    object called "basketball hovers" (which no camera could ever find)."""
    from geomanip.constraints.relations import parse_relation
    from geomanip.program.ir import Constraint, ConstraintKind
    from geomanip.program.refs import parse_ref

    ball, rim = parse_ref("the center of the body of the basketball"), parse_ref("the center of the rim of the hoop")
    c = Constraint(ConstraintKind.SUBGOAL, (ball, rim),
                   "the center of the body of the basketball hovers at 10 cm over the center of the rim of the hoop")
    rel = parse_relation(c)
    assert rel.a == ball and rel.b == rim  # type: ignore[attr-defined]
