"""Striking verbs, a point on an axis at an offset, and geometry words the feature vocabulary
does not know: each reads to a typed relation whose references compute (the static check and
the run agree), with a cost that is 0 when it holds, positive when not, and exact gradients."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.compile import compile_stage
from geomanip.constraints.relation_types import Coincide, Colinear, Positional, Press, Relation
from geomanip.constraints.relations import known_geometry, parse_description, parse_relation
from geomanip.constraints.units import Band
from geomanip.geometry.features import Side, is_geometry_word, side_surface
from geomanip.program.ir import Constraint, ConstraintKind, GeometricRef, Stage, StageKind
from geomanip.program.refs import parse_ref
from tests.constraints.test_wide_relations import (
    BALL,
    BOX_CENTER,
    BOXP,
    CLOUDS,
    START,
    _ball_at,
    _x,
)

G = GeometricRef
TOOL = G("center", "head", "mallet")
PEG = G("area", "top", "peg")
GRIP = G("center", "gripper", "robot")
KNOB = G("area", "body", "knob")

FORMS: list[tuple[str, Relation]] = [
    ("the center of the head of the mallet hits the top of the peg", Coincide(TOOL, PEG)),
    ("the center of the head of the mallet strikes the top of the peg", Coincide(TOOL, PEG)),
    ("the center of the head of the mallet knocks on the top of the peg", Coincide(TOOL, PEG)),
    ("the center of the head of the mallet taps the top of the peg", Coincide(TOOL, PEG)),
    ("the center of the head of the mallet pushes against the top of the peg", Coincide(TOOL, PEG)),
    ("the center of the head of the mallet strikes the top of the peg by 1 cm", Press(TOOL, PEG, Band.exactly(0.01))),
    ("the center of the gripper of the robot is on the axis of the knob, 8 cm behind the knob",
     Positional(GRIP, KNOB, Side.BACK, Band.exactly(0.08), directly=True)),
    ("the center of the gripper of the robot is on the axis of the knob and 8 cm to the left of it",
     Positional(GRIP, G("center", "body", "knob"), Side.LEFT, Band.exactly(0.08), directly=True)),
    ("the center of the gripper of the robot lies along the normal of the knob; 4 cm above the knob",
     Positional(GRIP, KNOB, Side.TOP, Band.exactly(0.04), directly=True)),
    ("the center of the gripper of the robot is on the axis of the knob", Colinear(G("axis", "body", "knob"), GRIP)),
]  # fmt: skip


@pytest.mark.parametrize(("description", "expected"), FORMS, ids=[f[0][:70] for f in FORMS])
def test_description_reads_to_its_relation(description: str, expected: Relation) -> None:
    assert parse_description(description) == expected


@pytest.mark.parametrize(("description", "expected"), FORMS, ids=[f[0][:70] for f in FORMS])
def test_printed_relation_reads_back(description: str, expected: Relation) -> None:
    """describe() of the relation reads back as the same relation."""
    assert parse_description(expected.describe()) == expected


def test_a_negated_strike_is_still_a_clearance() -> None:
    """"does not hit" keeps meaning clearance, not contact."""
    rel = parse_description("the center of the gripper of the robot does not hit the body of the box")
    assert type(rel).__name__ == "Clearance"


# --------------------------------------------------------------------------- costs

BALL_D = "the center of the body of the ball"
EX, EY, UP = np.eye(3)
BOTTOM = side_surface(CLOUDS.get(BOXP), Side.BOTTOM).point

CASES = [
    (f"{BALL_D} hits the center of the body of the box", _ball_at(BOX_CENTER), _ball_at(BOX_CENTER + 0.05 * EX)),
    (f"{BALL_D} is on the axis of the body of the box, 10 cm in front of the center of the body of the box",
     _ball_at(BOX_CENTER + 0.1 * EY), _ball_at(BOX_CENTER + 0.1 * EY + 0.03 * EX)),
    (f"{BALL_D} is below the bottom board of the body of the box by 2 cm",
     _ball_at(BOTTOM - 0.02 * UP), _ball_at(BOTTOM + 0.02 * UP)),
    (f"{BALL_D} is below the exact wobble of the body of the box by 2 cm",
     _ball_at(BOX_CENTER - 0.02 * UP), _ball_at(BOX_CENTER + 0.02 * UP)),
]  # fmt: skip


def _stage(*descs: str) -> Stage:
    return Stage("test", StageKind.MOVE, None, tuple(Constraint(ConstraintKind.SUBGOAL, (), d) for d in descs), ())


@pytest.mark.parametrize("i", range(len(CASES)), ids=[c[0][:70] for c in CASES])
def test_cost_is_zero_when_it_holds_and_positive_when_not(i: int) -> None:
    desc, good, bad = CASES[i]
    (term,) = compile_stage(_stage(desc), CLOUDS, START, BALL).subgoal
    assert term.value(good) < 1e-9, term.value(good)
    assert term.value(bad) > term.tolerance, term.value(bad)


@settings(max_examples=25, deadline=None)
@given(st.tuples(*[st.floats(-0.5, 0.5)] * 3, *[st.floats(-2.0, 2.0)] * 3))
def test_gradients_match_central_differences(xs: tuple[float, ...]) -> None:
    cs = compile_stage(_stage(*(c[0] for c in CASES)), CLOUDS, START, BALL)
    x = np.array(xs) + _x(START.translation)
    h = 1e-6
    for term in cs.terms:
        _, g = term.value_and_grad(x)
        fd = np.array([(term.value(x + h * e) - term.value(x - h * e)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(g, fd, atol=2e-5, rtol=1e-4, err_msg=term.name)


# --------------------------------------------------------------------------- geometry words

_LEADS = ("", "exact ", "top ", "bottom ", "left ", "front ", "upper ", "very ", "hinge ", "door ", "wobbly ")
_NOUNS = ("board", "shelf", "knob", "axis", "center", "panel", "gizmo", "edge", "wobble", "surface", "tier")


def _refs(rel: Relation) -> list[GeometricRef]:
    out: list[GeometricRef] = []
    for v in vars(rel).values():
        if isinstance(v, GeometricRef):
            out.append(v)
        elif hasattr(v, "__dataclass_fields__") and not isinstance(v, Band):
            out.extend(_refs(v))
    return out


@settings(max_examples=80, deadline=None)
@given(st.sampled_from(_LEADS), st.sampled_from(_NOUNS), st.sampled_from(["is above", "is below", "touches"]))
def test_whatever_geometry_word_reads_typed_it_also_compiles(lead: str, noun: str, verb: str) -> None:
    """A geometry phrase the vocabulary does not know never reaches the compiler: every
    reference of the typed relation has a known word, and the stage compiles on clouds."""
    other = f"the {lead}{noun} of the body of the box"
    c = Constraint(ConstraintKind.SUBGOAL, (parse_ref(BALL_D), parse_ref(other)), f"{BALL_D} {verb} {other} by 2 cm")
    rel = parse_relation(c)
    assert all(is_geometry_word(r.geometry) for r in _refs(rel)), rel
    cs = compile_stage(Stage("t", StageKind.MOVE, None, (c,), ()), CLOUDS, START, BALL)
    assert len(cs.subgoal) == 1


def test_known_geometry_keeps_part_object_and_robot_words() -> None:
    """Only the geometry word changes; the robot's own words stay as written."""
    assert known_geometry(G("bottom board", "middle stack", "shelf")) == G("bottom surface", "middle stack", "shelf")
    assert known_geometry(G("hinge axis", "body", "door")) == G("axis", "body", "door")
    assert known_geometry(G("gizmo", "lid", "jar")) == G("area", "lid", "jar")
    robot = G("approach vector", "gripper", "robot")
    assert known_geometry(robot) is robot


@pytest.mark.parametrize(
    ("description", "kind"),
    [
        ("the center of the gripper of the robot is directly above the center of the handle of the tap by 5 cm",
         "Positional"),
        ("the center of the striking face of the mallet is above the top of the peg by 2 cm", "Positional"),
        ("the center of the striking face of the mallet touches the top of the peg", "Contact"),
        ("the center of the head of the mallet is hitting the top of the peg", "Coincide"),
    ],
)  # fmt: skip
def test_strike_words_that_are_nouns_or_adjectives_are_not_strikes(description: str, kind: str) -> None:
    """'the tap' (a faucet) and 'the striking face' name things; only verbs strike."""
    assert type(parse_description(description)).__name__ == kind
