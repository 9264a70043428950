"""References of four or more segments ("the center of the handle of the door of the
cabinet": part "handle of door" of the cabinet) and words for small protruding parts an object
lacks ("the green tab of the round ring"): each maps to the part it means, never silently to
the whole object, and the mapping says how."""

from __future__ import annotations

import pytest

from geomanip.perception.selection import LabelSelector
from geomanip.program.ir import PartRef
from geomanip.program.refs import parse_ref


@pytest.mark.parametrize(
    ("task", "ref", "obj", "labels", "op"),
    [
        # X of another object Y, written under the object that holds Y
        ("door-open", "the center of the handle of the door of the cabinet", "door", ("door_link.handle",), None),
        ("door-close", "the axis of the hinge of the door of the safe", "door", ("door_link.hinge",), None),
        ("hammer", "the center of the head of the nail of the box", "nail", ("nail_link",), None),
        ("handle-press", "the center of the top of the red handle of the box", "red handle",
         ("handle_link.grip",), "top surface"),
        # X a geometry word on a part word Y of the same object
        ("basketball", "the center of the rim of the hoop of the basket", "basketball hoop", ("hooplink",), "rim"),
        ("shelf-place", "the center of the opening of the middle stack of the shelf", "shelf",
         ("shelf.middle",), "rim"),
        # X a part word of the object, Y one of its parts
        ("basketball", "the top of the backboard of the hoop of the basket", "basketball hoop",
         ("backboardlink.backboard",), None),
    ],
)
def test_a_part_of_a_part_maps_to_the_inner_part(task: str, ref: str, obj: str, labels: tuple[str, ...],
                                                 op: str | None) -> None:
    """'X of Y' in the part slot resolves X on what Y names, with no fallback."""
    part = parse_ref(ref).part_ref
    res = LabelSelector.for_metaworld(task).resolve_part(part)
    assert (res.object_name, res.labels, res.op, res.fallback) == (obj, labels, op, False), res.text


def test_a_nested_reference_resolves_like_its_short_form() -> None:
    """'the handle of the door of the cabinet' means what 'the handle of the door' means."""
    sel = LabelSelector.for_metaworld("door-open")
    long = sel.resolve_part(parse_ref("the center of the handle of the door of the cabinet").part_ref)
    short = sel.resolve_part(PartRef("handle", "door"))
    assert (long.object_name, long.labels, long.op) == (short.object_name, short.labels, short.op)
    assert "'handle' of 'door'" in long.part_how


def test_an_unknown_inner_part_is_not_read_as_a_part_of_the_inner_object() -> None:
    """'the chimney of the door of the cabinet': the door has no chimney, so no 'X of Y' mapping
    is claimed (the phrase still lands on the door it names, by the later rules)."""
    res = LabelSelector.for_metaworld("door-open").resolve_part(PartRef("chimney of door", "cabinet"))
    assert "'chimney' of 'door'" not in res.part_how and res.labels == ("door_link.door",), res.text


@pytest.mark.parametrize(
    ("task", "part", "obj", "labels", "op"),
    [
        ("assembly", "green tab", "round ring", ("asmbly_peg.handle",), None),
        ("assembly", "knob", "ring", ("asmbly_peg.handle",), None),
        ("assembly", "top of green tab", "ring", ("asmbly_peg.handle",), "top surface"),
        ("assembly", "small lever", "green wrench", ("asmbly_peg.handle",), None),
    ],
)
def test_a_protruding_part_word_means_the_handle_like_part(task: str, part: str, obj: str,
                                                           labels: tuple[str, ...], op: str | None) -> None:
    """'tab', 'knob', 'lever' the object lacks → its handle, recorded as such."""
    res = LabelSelector.for_metaworld(task).resolve_part(PartRef(part, obj))
    assert (res.labels, res.op, res.fallback) == (labels, op, False), res.text
    assert "handle-like part" in res.part_how


def test_a_protruding_part_word_on_an_object_without_a_handle_falls_back() -> None:
    """The red stick has no handle-like part: 'the tab of the red stick' is a fallback."""
    res = LabelSelector.for_metaworld("assembly").resolve_part(PartRef("tab", "red stick"))
    assert res.fallback, res.text
