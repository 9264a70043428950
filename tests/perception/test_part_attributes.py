"""Part phrases with colour and size words, and part phrases that name another scene object:
each maps to the part it means, never silently to the whole object; only a truly unknown part
word falls back, and :func:`fallback_parts` lists those fallbacks for a static check."""

from __future__ import annotations

import pytest

from geomanip.perception.selection import LabelSelector, fallback_parts
from geomanip.planning.library import load_program
from geomanip.program.ir import PartRef
from geomanip.program.text import parse_program
from tests.perception.test_open_vocabulary import LIBRARY_TASKS


@pytest.mark.parametrize(
    ("task", "part", "obj", "labels"),
    [
        # attribute words dropped before the part word is looked up
        ("faucet-close", "little lever", "tap", ("faucet_link2.handle",)),
        ("hammer", "heavy grey head", "red hammer", ("hammer.head",)),
        ("door-close", "long silver grip", "door", ("door_link.handle",)),
        # the part phrase is another object of the scene, or a part name of one
        ("door-open", "silver knob", "safe", ("door_link.handle",)),
        ("hammer", "grey nail", "wooden block", ("nail_link",)),
        ("assembly", "red peg", "green wrench", ("peg",)),
        ("button-press-topdown", "red push button", "black box", ("button",)),
        ("handle-press", "red lever", "housing", ("handle_link.grip",)),
        # a part word of another object inside the phrase
        ("door-close", "long handle bar", "vault", ("door_link.handle",)),
        # a geometry word whose other words are only attributes: the object's default parts
        ("door-open", "inner face", "cabinet door", ("door_link.door",)),
        ("faucet-open", "grey pillar", "spigot", ("faucet_link",)),
    ],
)
def test_attribute_and_other_object_part_phrases_map_to_their_part(task: str, part: str, obj: str,
                                                                   labels: tuple[str, ...]) -> None:
    """The labels are the part's, the mapping is no fallback and says how it was found."""
    res = LabelSelector.for_metaworld(task).resolve_part(PartRef(part, obj))
    assert res.labels == labels and not res.fallback, res.text
    assert res.part_how


def test_other_object_mapping_names_the_object_it_used() -> None:
    """A part phrase naming another object is recorded under that object, not the written one."""
    res = LabelSelector.for_metaworld("hammer").resolve_part(PartRef("grey nail", "wooden block"))
    assert res.object_name == "nail" and "another object" in res.part_how


def test_geometry_on_a_part_phrase_that_names_another_object() -> None:
    """'the top of the red push button of the black box': the op applies to the button."""
    res = LabelSelector.for_metaworld("button-press").resolve_part(PartRef("top of red push button", "black box"))
    assert res.labels == ("button",) and res.op == "top surface" and not res.fallback, res.text


def test_vague_or_unknown_part_phrase_still_falls_back() -> None:
    """A vague noun with a colour, or a word no object knows, is the whole object, as a fallback."""
    sel = LabelSelector.for_metaworld("faucet-open")
    for part in ("chimney", "shiny chimney", "green thing"):
        res = sel.resolve_part(PartRef(part, "faucet"))
        assert res.fallback and res.labels == sel.find_object("faucet").default, res.text


def test_fallback_parts_lists_exactly_the_fallbacks() -> None:
    """Known parts (also via another object) are not listed; the unknown part word is, once."""
    program = parse_program(
        '- "turn the tap":\n'
        '  - "grasp" stage: (stage 1)\n'
        '    - <"grasp", "the little lever of the tap">\n'
        '  - "turn" stage: (stage 2)\n'
        '    - <"sub-goal constraints", "the center of the chimney of the tap", "the axis of the base of the tap", '
        '"the center of the chimney of the tap is above the axis of the base of the tap by 5 cm">\n'
        '    - <"sub-goal constraints", "the center of the chimney of the tap", "the center of the gripper of the robot", '
        '"the center of the chimney of the tap is above the center of the gripper of the robot by 1 cm">\n'
    )
    found = fallback_parts(program, LabelSelector.for_metaworld("faucet-open"))
    assert [r.part.key for r in found] == ["the chimney of the tap"]
    assert found[0].fallback and "chimney" in found[0].text


@pytest.mark.parametrize("task", LIBRARY_TASKS)
def test_library_programs_have_no_fallbacks(task: str) -> None:
    """Every part our own programs name is a known part, none a whole-object fallback."""
    program = load_program("metaworld", task).program
    assert fallback_parts(program, LabelSelector.for_metaworld(task)) == []
