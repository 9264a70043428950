"""Tests of the Markdown extractor on realistic model answers and on printed programs."""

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
    StageKind,
    TaskProgram,
    extract_program,
    extract_programs,
    parse_program,
    parse_programs,
    print_program,
)
from tests.program.strategies import programs

MD = Path(__file__).parent / "data" / "markdown"
APPENDIX = (Path(__file__).parent / "data" / "appendix_examples.txt").read_text(encoding="utf-8")
G, M, R = StageKind.GRASP, StageKind.MOVE, StageKind.RELEASE


def _answer(name: str) -> str:
    return (MD / name).read_text(encoding="utf-8")


def _shape(p: TaskProgram) -> list[tuple[str, StageKind, int, int, bool]]:
    return [(s.name, s.kind, len(s.subgoals), len(s.paths), s.flow is not None) for s in p.stages]


def test_headings_answer_ignores_labels_prose_and_summary() -> None:
    p = extract_program(_answer("headings.md"), task="put the ring on the stick")
    assert p.task == "put the ring on the stick"
    assert _shape(p) == [
        ("grasp the ring", G, 1, 0, False),
        ("align the ring with the stick", M, 2, 0, False),
        ("lower the ring onto the stick", M, 1, 1, True),
        ("release the ring", R, 0, 0, False),
    ]
    assert p.stages[0].grasp_target == PartRef("rim", "ring")
    assert p.stages[2].flow == FlowConstraint(
        "the ring is around the stick", "go to stage 4 if satisfied; repeat stage 2 if not"
    )


def test_bold_numbered_answer_with_code_spans_and_italic_note() -> None:
    p = extract_program(_answer("bold_numbered.md"))
    assert p.task == ""
    assert _shape(p) == [
        ("pick up the sponge", G, 1, 0, False),
        ("press the sponge onto the table", M, 1, 0, False),
        ("wipe to the left", M, 1, 1, True),
        ("let go of the sponge", R, 0, 0, False),
    ]
    flow = p.stages[2].flow
    assert flow is not None and flow.condition == "repeat this stage 3 times"
    assert flow.note == "go to stage 3 if not yet done 3 times; go to stage 4 otherwise"
    assert p.stages[1].subgoals[0].refs == (
        GeometricRef("bottom area", "body", "sponge"),
        GeometricRef("area", "surface", "table"),
    )


def test_fenced_answer_equals_the_text_parse_of_the_fence() -> None:
    answer = _answer("fenced.md")
    fence = answer.split("```text\n", 1)[1].split("```", 1)[0]
    p = extract_program(answer)
    assert p == parse_program(fence)
    assert p.task == "pour water from the bottle into the glass"
    assert [s.kind for s in p.stages] == [G, M, M, M, R]
    assert p.stages[0].grasp_target == PartRef("neck", "bottle")


def test_plain_stage_lines_task_line_multiline_tuple_and_dash_note() -> None:
    p = extract_program(_answer("stage_lines.md"), task="ignored because the answer names one")
    assert p.task == "press the red button"
    assert _shape(p) == [
        ("close the gripper", G, 0, 0, False),
        ("move above the button", M, 1, 1, False),
        ("press", M, 1, 0, False),
    ]
    assert p.stages[0].grasp_target is None
    assert p.stages[1].paths[0].kind is ConstraintKind.PATH  # "path constaints"
    assert p.stages[2].subgoals[0].note == "the button clicks when pressed 1 cm deep"


def test_plan_list_before_the_details_is_not_read_as_stages() -> None:
    p = extract_program(_answer("plan_then_details.md"))
    assert _shape(p) == [
        ("grasp the drawer handle", G, 1, 0, False),
        ("pull the drawer open", M, 1, 1, False),
        ("release", R, 0, 0, False),
    ]
    assert p.stages[0].grasp_target == PartRef("handle", "drawer")  # "the area of the handle …"
    assert p.stages[1].subgoals[0].refs[1] == GeometricRef("center", "body", "drawer")
    assert p.stages[1].paths[0].note == "keep the handle level"


def test_appendix_tasks_read_the_same_in_markdown_mode() -> None:
    text_progs = parse_programs(APPENDIX)
    md_progs = extract_programs(APPENDIX)
    # Markdown mode ignores indentation, so the headerless examples at the end join the last
    # task; every other task is identical.
    assert md_progs[:5] == text_progs[:5]
    assert md_progs[5].stages[:3] == text_progs[5].stages


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs)
def test_extractor_reads_printed_programs_back(p: TaskProgram) -> None:
    printed = print_program(p)
    assert extract_program(printed) == p
    assert extract_program(f"Here you go:\n\n```\n{printed}```\n\nDone.\n") == p


MALFORMED_MD = [
    (
        "tuple before any header",
        'First:\n<"grasp", "the cup">\n### Stage 1: x\n',
        "outside any stage",
    ),
    ("bad tuple type", '### Stage 1: x\n- <"grasping constraints", "a">\n', "unknown tuple type"),
    ("unterminated", '### Stage 1: x\n- <"grasp", "the cup>\n', "unterminated"),
    ("no stages", "I cannot help with that.\n", "no stages"),
    ("empty answer", "", "empty"),
    ("missing <", '### Stage 1: x\n- "grasp", "the cup">\n', "opening '<'"),
    (
        "two tasks",
        'Task: a\n### Stage 1: x\n- <"release">\nTask: b\n### Stage 1: y\n- <"release">\n',
        "2 tasks",
    ),
    (
        "two flows",
        '### Stage 1: x\n- <"flow constraints", "a">\n- <"flow constraints", "b">\n',
        "at most one",
    ),
]


@pytest.mark.parametrize(("text", "needle"), [(t, n) for _, t, n in MALFORMED_MD],
                         ids=[i for i, _, _ in MALFORMED_MD])  # fmt: skip
def test_malformed_answers_raise_with_position(text: str, needle: str) -> None:
    with pytest.raises(ProgramError) as info:
        extract_program(text)
    assert info.value.line > 0 and info.value.column > 0
    assert needle in str(info.value)


def test_heading_names_keep_inner_quotes_and_unwrap_whole_quotes() -> None:
    answer = (
        '### Stage 1: Grasp the "red" block\n- <"grasp", "the red block">\n'
        '**Stage 2 ("lift it"):**\n- <"sub-goal constraints", "the center of the red block", "up">\n'
        "  *(go to stage 3 if satisfied)*\n"
    )
    p = extract_program(answer)
    assert [s.name for s in p.stages] == ['grasp the "red" block', "lift it"]
    assert p.stages[1].subgoals[0].note == "go to stage 3 if satisfied"


def test_table_pipes_around_a_tuple_are_not_a_note() -> None:
    answer = '### Stage 1: grasp\n| 1 | <"grasp", "the cup"> |\n| 2 | <"sub-goal constraints", "the center of the cup", "up"> | (lift) |\n'
    st = extract_program(answer).stages[0]
    assert st.grasp_target == PartRef("body", "cup")
    assert st.subgoals[0].note == "lift"


def test_two_tasks_error_points_at_the_second_task() -> None:
    answer = 'Task: a\n### Stage 1: x\n- <"release">\n\nTask: b\n### Stage 1: y\n- <"release">\n'
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert (info.value.line, info.value.column) == (5, 1)


def test_prefixed_tuples_and_arrow_notes() -> None:
    answer = (
        "**Stage 1 - Grasp the mug**\n"
        'Sub-goal constraint 1: <"grasp", "the handle of the mug">\n'
        "**Stage 2 - Carry it**\n"
        '- Flow constraint: <"flow constraints", "the mug is above the coaster"> -> go to stage 3'
        " if satisfied\n"
    )
    p = extract_program(answer)
    assert [s.name for s in p.stages] == ["grasp the mug", "carry it"]
    assert p.stages[1].flow == FlowConstraint(
        "the mug is above the coaster", "go to stage 3 if satisfied"
    )
