"""Open-vocabulary part names: every name a model may write maps to the right object, part
labels and mask operation, and says which mapping it made; only names no object is plausibly
meant by are errors, and those list the valid names."""

from __future__ import annotations

import pytest

from geomanip.envs.metaworld_scene import SCENES, SceneObject
from geomanip.errors import PerceptionError
from geomanip.perception.mask_ops import DEPTH_OPS, MASK_OPS
from geomanip.perception.names import (
    GENERIC_PART_WORDS,
    PART_GEOMETRY,
    edit_distance,
    fuzzy_score,
    normal_form,
    singular,
    split_attributes,
    words_of,
)
from geomanip.perception.selection import LabelSelector, unmappable_parts
from geomanip.planning.library import load_program
from geomanip.program.ir import PartRef
from geomanip.program.text import parse_program

TASKS = sorted(SCENES)
LIBRARY_TASKS = [
    "assembly", "basketball", "button-press", "button-press-topdown", "door-close", "door-open",
    "faucet-close", "faucet-open", "hammer", "handle-press", "shelf-place",
]  # fmt: skip


def objects(task: str) -> list[tuple[str, SceneObject]]:
    return [(task, o) for o in SCENES[task].objects]


ALL_OBJECTS = [pair for task in TASKS for pair in objects(task)]


def spellings(name: str) -> list[str]:
    """Ways a model writes the same name: article, case, hyphens, plural, possessive."""
    out = [name, f"the {name}", f"The {name.title()}", name.replace(" ", "-"), f"a {name}"]
    if not name.endswith("s"):
        out.append(f"the {name}{'es' if name.endswith(('x', 'ch', 'sh')) else 's'}")
    return out


@pytest.mark.parametrize(("task", "obj"), ALL_OBJECTS, ids=lambda v: v if isinstance(v, str) else v.names[0])
def test_every_name_of_every_object_maps_to_it(task: str, obj: SceneObject) -> None:
    """Each name (in any spelling) finds its own object, and "the body of <name>" its default
    parts (or the part a part name means), with the rule recorded; a support's whole is its
    top layer (its ``support_op``)."""
    sel = LabelSelector.for_metaworld(task)
    for name in obj.names:
        for spelled in spellings(name):
            assert sel.find_object(spelled) is obj, (task, spelled)
        res = sel.resolve_part(PartRef("body", name))
        assert res.labels == obj.default and res.op == obj.support_op and not res.fallback
        assert res.object_how and res.part_how and name in res.text
    for name, word in obj.part_names.items():
        assert sel.find_object(name) is obj
        assert sel.resolve_part(PartRef("body", name)).labels == obj.parts[word], name


@pytest.mark.parametrize(("task", "obj"), ALL_OBJECTS, ids=lambda v: v if isinstance(v, str) else v.names[0])
def test_every_part_word_maps_to_its_labels_under_every_name(task: str, obj: SceneObject) -> None:
    """A part word of an object selects its labels whichever name the object is called by."""
    sel = LabelSelector.for_metaworld(task)
    for word, labels in obj.parts.items():
        if word in GENERIC_PART_WORDS:
            continue
        for name in obj.names:
            res = sel.resolve_part(PartRef(word, name))
            # a part word meaning a support's whole (the table's 'top') is its top layer
            op = obj.support_op if labels == obj.default else None
            assert res.labels == labels and res.op == op, (task, word, name, res.text)
            assert "part word" in res.part_how


@pytest.mark.parametrize(("task", "obj"), ALL_OBJECTS, ids=lambda v: v if isinstance(v, str) else v.names[0])
def test_geometry_words_map_to_default_parts_and_their_op(task: str, obj: SceneObject) -> None:
    """A geometry word the object has no part word for is its mask operation on the default
    parts; after a part word ("<geometry> of the <part>") on that part's labels."""
    sel = LabelSelector.for_metaworld(task)
    name = obj.names[0]
    part_words = {normal_form(w) for w in obj.parts}
    own_names = {normal_form(n) for n in (*obj.names, *obj.part_names)}
    own_names |= {split_attributes(n.split())[1] for n in own_names}
    some_part = next((w for w in obj.parts if w not in GENERIC_PART_WORDS and w not in PART_GEOMETRY), None)
    for word, op in PART_GEOMETRY.items():
        w = normal_form(word)
        if w in part_words or w in own_names or split_attributes(w.split())[1] in own_names:
            continue  # the object's own part word or name wins over the geometry word
        res = sel.resolve_part(PartRef(word, name))
        assert res.labels == obj.default, (task, word, res.text)
        assert res.op == (None if op == "whole" else op)
        assert f"op {op!r}" in res.part_how and not res.fallback
        if some_part is not None:
            sub = sel.resolve_part(PartRef(f"{word} of the {some_part}", name))
            assert sub.labels == obj.parts[some_part], (task, word, some_part, sub.text)
            assert sub.op == (None if op == "whole" else op)


@pytest.mark.parametrize("op", sorted(set(MASK_OPS) | set(DEPTH_OPS)))
def test_every_mask_operation_name_is_a_geometry_word(op: str) -> None:
    res = LabelSelector.for_metaworld("door-open").resolve_part(PartRef(op, "safe"))
    assert res.labels == ("doorlockB",) and res.op == (None if op == "whole" else op)


# The names the issue lists, and what they must mean.
ISSUE_NAMES = [
    ("shelf-place", "bottom surface", "blue cube", ("obj",), "bottom surface"),
    ("shelf-place", "top surface", "shelf", ("shelf", "shelf.middle"), "top surface"),
    ("shelf-place", "shelf opening", "shelf", ("shelf.middle",), None),
    ("shelf-place", "opening", "bookshelf", ("shelf.middle",), None),
    ("shelf-place", "front face", "blue block", ("obj",), "front face"),
    ("shelf-place", "body", "puck", ("obj",), None),
    ("shelf-place", "body", "rack", ("shelf", "shelf.middle"), None),
    ("assembly", "round ring", "green object", ("asmbly_peg.ring",), None),
    ("assembly", "rim", "green thing", ("asmbly_peg.ring",), None),
    ("assembly", "body", "round nut", ("asmbly_peg.ring",), None),
    ("assembly", "tip", "red stick", ("peg",), None),
    ("assembly", "top", "pole", ("peg",), None),
    ("assembly", "center", "peg", ("peg",), "center region"),
    ("assembly", "body", "green handle", ("asmbly_peg.handle",), None),
    ("basketball", "body", "orange ball", ("basketball",), None),
    ("basketball", "rim", "basket", ("hooplink",), None),
    ("basketball", "body", "net", ("hooplink",), None),
    ("basketball", "body", "backboard", ("backboardlink.backboard",), None),
    ("basketball", "edge", "hoop", ("hooplink",), None),
    ("basketball", "left side", "backboard", ("backboardlink.backboard",), "left edge"),
    ("button-press", "body", "red button", ("button",), None),
    ("button-press", "red button", "button", ("button",), None),
    ("button-press", "body", "button box", ("buttonbox",), None),
    ("button-press", "body", "switch", ("button",), None),
    ("button-press-topdown", "top surface", "box", ("buttonbox",), "top surface"),
    ("handle-press", "body", "lever", ("handle_link.grip",), None),
    ("handle-press", "top", "red handle", ("handle_link.grip",), None),
    ("faucet-open", "body", "handle", ("faucet_link2.handle",), None),
    ("faucet-open", "knob", "tap", ("faucet_link2.handle",), None),
    ("faucet-close", "body", "red lever", ("faucet_link2.handle",), None),
    ("door-open", "body", "handle", ("door_link.handle",), None),
    ("door-close", "body", "safe", ("doorlockB",), None),
    ("door-open", "front face", "door", ("door_link.door",), "front face"),
    ("hammer", "head", "hammer", ("hammer.head",), None),
    ("hammer", "head", "nail", ("nail_link",), None),
    ("hammer", "body", "wooden box", ("hammerblock",), None),
    ("hammer", "body", "peg board", ("hammerblock",), None),
    ("hammer", "handle", "red hammer", ("hammer.handle",), None),
    # the table is a support: as a whole it means its top layer
    ("hammer", "surface", "tabletop", ("tablelink",), "top surface"),
    ("hammer", "surface", "workspace", ("tablelink",), "top surface"),
    ("hammer", "body", "table", ("tablelink",), "top surface"),
]


@pytest.mark.parametrize(("task", "part", "obj", "labels", "op"), ISSUE_NAMES)
def test_model_names_map_to_the_intended_part(task: str, part: str, obj: str,
                                               labels: tuple[str, ...], op: str | None) -> None:
    res = LabelSelector.for_metaworld(task).resolve_part(PartRef(part, obj))
    assert (res.labels, res.op) == (labels, op), res.text
    assert res.part.key in res.text and "+".join(labels) in res.text


def test_colour_picks_the_object_and_a_wrong_colour_is_recorded() -> None:
    shelf = LabelSelector.for_metaworld("shelf-place")
    wrong = shelf.match_object("the red cube")
    assert wrong.obj.names[0] == "blue cube" and "does not match" in wrong.how
    assert shelf.match_object("the blue object").obj.names[0] == "blue cube"
    assembly = LabelSelector.for_metaworld("assembly")
    assert assembly.match_object("the green thing").obj.names[0] == "round ring"
    assert "colour 'green'" in assembly.match_object("the green thing").how
    assert assembly.match_object("the red item").obj.names[0] == "red stick"
    basketball = LabelSelector.for_metaworld("basketball")
    # a vague noun without colour: the one object meant to be moved
    assert basketball.match_object("the object").obj.names[0] == "basketball"


@pytest.mark.parametrize(
    ("task", "typo", "meant"),
    [
        ("basketball", "the baskteball", "basketball"),
        ("basketball", "the basketbal", "basketball"),
        ("basketball", "the basketbal hooop", "basketball hoop"),
        ("shelf-place", "the shelff", "shelf"),
        ("assembly", "the wrenche", "round ring"),
        ("hammer", "the hamer", "hammer"),
        ("door-open", "the dooor", "door"),
        ("faucet-open", "the faucett", "faucet"),
    ],
)
def test_fuzzy_names_map_and_say_so(task: str, typo: str, meant: str) -> None:
    m = LabelSelector.for_metaworld(task).match_object(typo)
    assert m.obj.names[0] == meant
    if normal_form(typo) not in {normal_form(n) for n in m.obj.names}:
        assert m.fuzzy and "fuzzy" in m.how


def test_unknown_part_word_is_the_whole_object_with_the_fallback_recorded() -> None:
    sel = LabelSelector.for_metaworld("basketball")
    res = sel.resolve_part(PartRef("seam", "ball"))
    assert res.labels == ("basketball",) and res.op is None and res.fallback
    assert "unknown part word 'seam'" in res.text
    typo = sel.resolve_part(PartRef("backbord", "hoop"))
    assert typo.labels == ("backboardlink.backboard",) and typo.fuzzy


@pytest.mark.parametrize("task", TASKS)
def test_unknown_objects_raise_and_list_every_valid_name(task: str) -> None:
    sel = LabelSelector.for_metaworld(task)
    with pytest.raises(PerceptionError) as info:
        sel.resolve_part(PartRef("body", "teapot"))
    message = str(info.value)
    assert "teapot" in message
    for o in SCENES[task].objects:
        assert all(n in message for n in o.names)


def test_robot_words_say_how_to_name_the_robot() -> None:
    with pytest.raises(PerceptionError, match="of the robot"):
        LabelSelector.for_metaworld("basketball").resolve_part(PartRef("center", "gripper"))
    with pytest.raises(PerceptionError, match="gripper pose"):
        LabelSelector.for_metaworld("basketball").resolve_part(PartRef("gripper", "robot"))


@pytest.mark.parametrize("task", LIBRARY_TASKS)
def test_library_programs_map_completely(task: str) -> None:
    program = load_program("metaworld", task).program
    assert unmappable_parts(program, LabelSelector.for_metaworld(task)) == []


def test_unmappable_parts_lists_what_no_object_means() -> None:
    program = parse_program(
        '- "pour the tea":\n'
        '  - "grasp the ball" stage: (stage 1)\n'
        '    - <"grasp", "the body of the ball">\n'
        '  - "move" stage: (stage 2)\n'
        '    - <"sub-goal constraints", "the center of the body of the ball", "the center of the spout of the teapot", '
        '"the center of the body of the ball is above the center of the spout of the teapot by 5 cm">\n'
        '    - <"sub-goal constraints", "the center of the gripper of the robot", "the center of the rim of the basket", '
        '"the center of the gripper of the robot is above the center of the rim of the basket by 5 cm">\n'
    )
    found = unmappable_parts(program, LabelSelector.for_metaworld("basketball"))
    assert len(found) == 1 and found[0].startswith("the spout of the teapot:")
    assert "basketball hoop" in found[0]


def test_word_normal_forms() -> None:
    assert [singular(w) for w in ("boxes", "shelves", "balls", "bodies", "glass", "axis", "bus")] == [
        "box", "shelf", "ball", "body", "glass", "axis", "bus"]
    assert words_of("The Basketball-Hoop's rims") == ["basketball", "hoop", "rim"]
    assert edit_distance("kitten", "sitting") == 3 and edit_distance("", "abc") == 3
    assert fuzzy_score("basketbal hooop", "basketball hoop") == 1.0
    assert fuzzy_score("hop", "hoop") == 0.0  # words under 4 letters must match exactly
    assert fuzzy_score("teapot", "hoop") == 0.0
