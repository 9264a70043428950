"""Tests of the text form: the paper's appendix examples, parse∘print identity, malformed input."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from geomanip.errors import ProgramError
from geomanip.program import (
    ConstraintKind,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
    normalize_program,
    parse_program,
    parse_programs,
    print_program,
    print_programs,
)
from tests.program.strategies import programs

DATA = Path(__file__).parent / "data"
APPENDIX = (DATA / "appendix_examples.txt").read_text(encoding="utf-8")
G, M, R = StageKind.GRASP, StageKind.MOVE, StageKind.RELEASE
ROBOT_APPROACH = GeometricRef("heading direction", "gripper approach", "robot")


def _tasks() -> dict[str, TaskProgram]:
    return {p.task: p for p in parse_programs(APPENDIX)}


def test_appendix_block_reads_as_seven_programs_with_the_printed_stage_kinds() -> None:
    progs = parse_programs(APPENDIX)
    summary = [(p.task, tuple(s.kind for s in p.stages)) for p in progs]
    assert summary == [
        ("pouring liquid from teapot until the cup is filled", (G, M, M, M)),
        ("put red block on top of the blue block", (G, M, R)),
        ("open the door around the door hinge", (G, M, R)),
        ("cut the cucumber with the kitchen knife", (G, M, M, R)),
        ("open the drawer", (G, M, R)),
        ("press the button", (G, M, M)),
        ("", (M, M, M)),  # the single-stage orbit example and the two "..." flow stages
    ]


def test_teapot_example_structure() -> None:
    p = _tasks()["pouring liquid from teapot until the cup is filled"]
    s1, s2, s3, s4 = p.stages
    assert s1.name == "grasp teapot" and s1.grasp_target == PartRef("handle", "teapot")
    assert [c.refs[0] for c in s1.subgoals] == [
        ROBOT_APPROACH,
        GeometricRef("heading direction", "gripper binormal", "robot"),
    ]
    assert s1.subgoals[0].refs[1] == GeometricRef("plane", "surface", "table")
    assert s2.subgoals[0].refs == (
        GeometricRef("center", "teapot spout", "teapot"),
        GeometricRef("center", "cup opening", "cup"),
    )
    assert s3.subgoals[0].description.endswith("by 30 degress")  # the paper's typo kept
    assert s3.flow == FlowConstraint(
        "the cup is filled with water", "go to stage 3 if satisfied; goto stage 4 if not satisfied"
    )
    assert s4.subgoals[0].refs[0] == GeometricRef("area", "surface", "table")
    assert len(s4.subgoals) == 3 and not s4.paths and s4.flow is None


def test_appendix_sloppiness_is_repaired() -> None:
    t = _tasks()
    knife = t["cut the cucumber with the kitchen knife"]
    assert knife.stages[0].name == "grasp the kitchen knife"  # single-quoted header
    assert knife.stages[1].name == "hang the knife above the cucumber"  # no "stage:" word
    assert len(knife.stages[1].subgoals) == 3  # "sub-goal constaints"
    chop = knife.stages[2]
    assert [c.kind for c in chop.paths] == [ConstraintKind.PATH] * 2  # "path constaints"
    assert chop.paths[0].refs[0] == GeometricRef("axis", "body", "cucumer")  # typo kept
    assert chop.paths[0].note == "remain from the previous constraints"
    drawer = t["open the drawer"].stages[1].subgoals[0]
    assert drawer.refs[1] == GeometricRef("center", "body", "drawer")  # "the body the drawer"
    button = t["press the button"]
    assert button.stages[0].kind is G and button.stages[0].grasp_target is None  # <"grasp", "">
    assert button.stages[2].subgoals[0].refs[1] == GeometricRef("center", "body", "button")
    block = t["put red block on top of the blue block"]
    assert block.stages[0].grasp_target == PartRef("body", "red block")
    assert block.stages[1].subgoals[0].refs[0] == GeometricRef("center", "body", "red block")
    door = t["open the door around the door hinge"]
    assert door.stages[1].paths[0].refs[1] == GeometricRef("axis", "hinge", "door")


def test_single_stage_orbit_and_flow_examples() -> None:
    anon = _tasks()[""]
    orbit, flow3, flow4 = anon.stages
    assert orbit.name == "orbit in one circle by x cm"
    assert orbit.subgoals[0].refs == (
        GeometricRef("center", "body", "a"),
        GeometricRef("center", "body", "b"),  # "the center B"
    )
    assert orbit.flow == FlowConstraint("repeat this stage for 12 times (360 degrees in total)")
    assert flow3.name == "..." and flow3.flow is not None
    assert flow3.flow.note == "go to stage 3 if satisfied; goto stage 4 if not satisfied"
    assert flow4.flow is not None and flow4.flow.note is not None
    assert flow4.flow.note.endswith("goto stage 5 if not satisfied")


def test_every_appendix_program_prints_and_reads_back() -> None:
    progs = parse_programs(APPENDIX)
    for p in progs:
        assert parse_program(print_program(p)) == p
    named = [p for p in progs if p.task]
    assert parse_programs(print_programs(named)) == named


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_parse_of_print_is_identity_on_normalised_programs(p: TaskProgram) -> None:
    assert parse_program(print_program(p)) == p


def test_print_normalises_what_it_is_given() -> None:
    raw = TaskProgram(
        "  Put The `Ball`  in ",
        (
            Stage("Grasp  Ball", G, PartRef("The Body", "the Ball")),
            Stage("", R),
        ),
    )
    assert parse_program(print_program(raw)) == normalize_program(raw)
    assert normalize_program(raw).task == "put the ball in"


def test_canonical_print_layout() -> None:
    p = TaskProgram(
        "press",
        (
            Stage(
                'say "hi"',
                M,
                flow=FlowConstraint("repeat this stage 2 times", "a (b)"),
            ),
        ),
    )
    assert print_program(p) == (
        '- "press":\n'
        '  - "say \\"hi\\"" stage: (stage 1)\n'
        '    - <"flow constraints", "repeat this stage 2 times"> (a (b))\n'
    )


def test_multiline_tuple_trailing_comma_and_curly_quotes() -> None:
    text = (
        "- “grasp the cup” stage:\n"
        '  - <"grasp",\n'
        '      "the handle of the cup",>\n'
        '  - <"sub-goal constraints", "the heading direction of the gripper approach of the robot",\n'
        '     "the normal of the surface of the table",\n'
        '     "the heading direction … is parallel to the normal of the surface of the table">\n'
    )
    p = parse_program(text, task="Lift The Cup")
    assert p.task == "lift the cup"
    (st,) = p.stages
    assert st.name == "grasp the cup" and st.grasp_target == PartRef("handle", "cup")
    assert st.subgoals[0].refs[1] == GeometricRef("normal", "surface", "table")


def test_stray_backticks_and_quotes_inside_strings() -> None:
    text = (
        '- "hang" stage:\n'
        '  - <"sub-goal constraints", "the center of `the blade of the knife`", '
        '"the center of the body of the carrot", '
        '"the center of the knife is directly above `the center of the carrot by 10 cm"">\n'
    )
    (c,) = parse_program(text).stages[0].subgoals
    assert c.refs[0] == GeometricRef("center", "blade", "knife")
    assert c.description == (
        "the center of the knife is directly above the center of the carrot by 10 cm"
    )


def test_tuple_type_typos_within_two_edits_are_accepted() -> None:
    text = (
        '- "s" stage:\n'
        '  - <"Sub goal constarints", "the center of the cup", "x">\n'
        '  - <"path constraint", "the center of the cup", "y">\n'
        '  - <"flow constraint", "z">\n'
    )
    st = parse_program(text).stages[0]
    assert [c.kind for c in st.constraints] == [ConstraintKind.SUBGOAL, ConstraintKind.PATH]
    assert st.flow == FlowConstraint("z")


def test_comments_and_prose_outside_stages_are_ignored() -> None:
    text = '# a comment\nHere is a program:\n- "s" stage:\n  - <"release">\nThat was it.\n'
    assert parse_program(text).stages == (Stage("s", R),)


def test_several_tuples_on_one_line() -> None:
    text = '- "s" stage:\n  - <"grasp", "the teapot">, <"sub-goal constraints", "a"> (n)\n'
    st = parse_program(text).stages[0]
    assert st.grasp_target == PartRef("body", "teapot")
    assert st.subgoals[0].refs == () and st.subgoals[0].note == "n"


MALFORMED: list[tuple[str, str, str]] = [
    ("empty input", "", "empty"),
    ("blank input", "  \n\t\n", "empty"),
    ("prose only", "just some words\n", "no stages"),
    ("unterminated string", '- "s" stage:\n  - <"grasp", "the handle>\n', "unterminated"),
    (
        "unknown tuple type",
        '- "s" stage:\n  - <"sub-goal contraptions", "a", "b">\n',
        '"path constraints"',
    ),
    ("no refs, no description", '- "s" stage:\n  - <"sub-goal constraints">\n', "description"),
    ("release with an argument", '- "s" stage:\n  - <"release", "x">\n', "takes no strings"),
    (
        "two flow constraints",
        '- "s" stage:\n  - <"flow constraints", "a">\n  - <"flow constraints", "b">\n',
        "at most one",
    ),
    ("flow outside any stage", '<"flow constraints", "repeat 3 times">\n', "flow constraint"),
    ("tuple before any stage", '- <"grasp", "the cup">\n- "s" stage:\n', "outside any stage"),
    ("unclosed tuple", '- "s" stage:\n  - <"grasp", "the cup"\n  - <"release">\n', "not closed"),
    ("unclosed at end", '- "s" stage:\n  - <"grasp", "the cup"', "not closed"),
    ("extra closing bracket", '- "s" stage:\n  - <"release">>\n', "unbalanced"),
    ("missing opening bracket", '- "s" stage:\n  - "grasp", "the cup">\n', "opening '<'"),
    ("grasp with three elements", '- "s" stage:\n  - <"grasp", "a", "b">\n', "exactly one"),
    ("grasp with no target", '- "s" stage:\n  - <"grasp">\n', "exactly one"),
    (
        "two grasps",
        '- "s" stage:\n  - <"grasp", "a">\n  - <"grasp", "b">\n',
        "two grasp",
    ),
    ("grasp and release", '- "s" stage:\n  - <"grasp", "a">\n  - <"release">\n', "both"),
    (
        "empty description",
        '- "s" stage:\n  - <"sub-goal constraints", "the center of the cup", " `` ">\n',
        "empty",
    ),
    (
        "empty reference segment",
        '- "s" stage:\n  - <"sub-goal constraints", "the center of of the cup", "d">\n',
        "empty",
    ),
    ("task without stages", '- "task a":\n- "task b":\n', "no stages"),
    ("stage without tuples", '- "s" stage:\n- "t" stage:\n  - <"release">\n', "no tuples"),
    (
        "prose inside a stage",
        '- "s" stage:\n  - <"release">\n    and then wait a bit\n',
        "unexpected text",
    ),
    ("unquoted tuple", '- "s" stage:\n  - <grasp, the cup>\n', "quoted tuple type"),
    ("unterminated header", '- "grasp the cup stage:\n  - <"release">\n', "header"),
    ("empty flow condition", '- "s" stage:\n  - <"flow constraints", "">\n', "empty"),
    ("non-string element", '- "s" stage:\n  - <"grasp", the cup>\n', "quoted string"),
    ("missing comma", '- "s" stage:\n  - <"release" "x">\n', "unknown tuple type"),
    ("markdown heading in text mode", '### Stage 1: grasp\n- <"release">\n', "Markdown"),
    ("garbage grasp target", '- "s" stage:\n  - <"grasp", "of">\n', "empty"),
    (
        "two tasks for parse_program",
        '- "a":\n  - "s" stage:\n    - <"release">\n- "b":\n  - "t" stage:\n    - <"release">\n',
        "exactly one task",
    ),
]


@pytest.mark.parametrize(("text", "needle"), [(t, n) for _, t, n in MALFORMED],
                         ids=[i for i, _, _ in MALFORMED])  # fmt: skip
def test_malformed_input_raises_with_position_and_expectation(text: str, needle: str) -> None:
    with pytest.raises(ProgramError) as info:
        parse_program(text)
    err = info.value
    assert err.line > 0 and err.column > 0
    assert err.expected
    assert needle in str(err)


def test_error_positions_point_at_the_offending_text() -> None:
    text = '- "s" stage:\n  - <"grasp", "a">\n  - <"sub-goal contraptions", "a", "b">\n'
    with pytest.raises(ProgramError) as info:
        parse_program(text)
    assert (info.value.line, info.value.column) == (3, 6)  # the opening quote of the type
    for word in ('"sub-goal constraints"', '"grasp"', '"release"', '"flow constraints"'):
        assert word in info.value.expected


def test_a_parenthesised_line_right_after_a_tuple_is_its_note() -> None:
    text = (
        '- "fill" stage:\n'
        '  - <"flow constraints", "the cup is full">\n'
        "    (go to stage 2 if satisfied; go to stage 1 if not)\n"
        '  - <"sub-goal constraints", "the center of the cup", "d"> (own note)\n'
        "    (a second remark is prose inside the stage)\n"
    )
    with pytest.raises(ProgramError) as info:
        parse_program(text)
    assert info.value.line == 5
    st = parse_program(text.rsplit("\n", 2)[0] + "\n").stages[0]
    assert st.flow == FlowConstraint(
        "the cup is full", "go to stage 2 if satisfied; go to stage 1 if not"
    )
    assert st.subgoals[0].note == "own note"


def test_single_quoted_tuples_and_apostrophes() -> None:
    text = "- 's' stage:\n  - <'grasp', 'the robot's handle of the mug'>\n"
    st = parse_program(text).stages[0]
    assert st.grasp_target == PartRef("robot's handle", "mug")


def test_two_tasks_error_points_at_the_second_task() -> None:
    text = '- "a":\n  - "s" stage:\n    - <"release">\n- "b":\n  - "t" stage:\n    - <"release">\n'
    with pytest.raises(ProgramError) as info:
        parse_program(text)
    assert (info.value.line, info.value.column) == (4, 1)
    assert [p.task for p in parse_programs(text)] == ["a", "b"]
