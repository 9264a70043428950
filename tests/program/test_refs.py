"""Tests of the reference parser: the spec's examples, repairs, errors, canonical round trip."""

from __future__ import annotations

import pytest
from hypothesis import given

from geomanip.errors import ProgramError
from geomanip.program import GeometricRef, PartRef, parse_part, parse_ref
from geomanip.program.refs import is_canonical_part, is_canonical_ref, is_geometry_word
from tests.program.strategies import geometric_refs, part_refs


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("the center of the body of the ball", ("center", "body", "ball")),
        ("The  Center of the   Rim of the Hoop", ("center", "rim", "hoop")),
        ("the heading direction of the gripper approach of the robot",
         ("heading direction", "gripper approach", "robot")),
        ("the center of the red block", ("center", "body", "red block")),
        ("the left edge of the table", ("left edge", "body", "table")),
        ("the front side of the box", ("front side", "body", "box")),
        ("the surface of the table", ("area", "surface", "table")),
        ("the handle of the cup", ("area", "handle", "cup")),
        ("the center of the body the drawer", ("center", "body", "drawer")),
        ("the center of body of the button", ("center", "body", "button")),
        ("the center B", ("center", "body", "b")),
        ("the center of A", ("center", "body", "a")),
        ("`the center of the carrot`", ("center", "body", "carrot")),
        ('the "center" of the "cup"', ("center", "body", "cup")),
        ("the axis of the cucumer", ("axis", "body", "cucumer")),
        ("a center of an apple", ("center", "body", "apple")),
        ("the center of the rim of the top of the hoop", ("center", "rim of top", "hoop")),
        ("the teapot", ("area", "body", "teapot")),
    ],
)  # fmt: skip
def test_parse_ref_examples(text: str, expected: tuple[str, str, str]) -> None:
    assert parse_ref(text) == GeometricRef(*expected)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("the handle of the teapot", ("handle", "teapot")),
        ("the area of the handle of the teapot", ("handle", "teapot")),
        ("the body of the banana", ("body", "banana")),
        ("the teapot", ("body", "teapot")),
        ("the center of the teapot", ("body", "teapot")),
        ("The Gripper of the Robot", ("gripper", "robot")),
        ("the handle of the lid of the pot", ("handle of lid", "pot")),
    ],
)
def test_parse_part_examples(text: str, expected: tuple[str, str]) -> None:
    assert parse_part(text) == PartRef(*expected)


@pytest.mark.parametrize(
    "text", ["", "   ", "the", "`` \"\"", "of", "the center of", "of the cup", "the center of of the cup",
             "the center", "the center of the ???", "!!"],
)  # fmt: skip
def test_parse_ref_rejects_empty_and_garbage(text: str) -> None:
    with pytest.raises(ProgramError) as info:
        parse_ref(text)
    assert "the <geometry> of the <part> of the <object>" in info.value.expected


@pytest.mark.parametrize("text", ["", "of", "the handle of", "the center"])
def test_parse_part_rejects_empty_and_garbage(text: str) -> None:
    with pytest.raises(ProgramError):
        parse_part(text)


def test_geometry_words() -> None:
    assert all(is_geometry_word(w) for w in ("center", "heading direction", "top edge", "tip"))
    assert not any(is_geometry_word(w) for w in ("surface", "handle", "body", "rim"))


@given(geometric_refs)
def test_canonical_refs_read_back_from_their_text(ref: GeometricRef) -> None:
    assert parse_ref(ref.text) == ref
    assert is_canonical_ref(ref)


@given(part_refs)
def test_canonical_parts_read_back_from_their_key(part: PartRef) -> None:
    assert parse_part(part.key) == part
    assert is_canonical_part(part)


def test_non_canonical_refs_are_detected() -> None:
    assert not is_canonical_ref(GeometricRef("center of mass", "body", "ball"))
    assert not is_canonical_ref(GeometricRef("center", "", "ball"))
    assert not is_canonical_part(PartRef("left edge", "table"))
