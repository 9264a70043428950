"""Tests of the layouts models write: flows gathered at the end, the cost-code form, JSON,
numbered stages and the other Markdown sloppiness; each accepted form reads back exactly."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geomanip.errors import ProgramError
from geomanip.program import (
    FlowConstraint,
    GeometricRef,
    PartRef,
    StageKind,
    TaskProgram,
    extract_program,
    extract_programs,
    print_program,
    to_json_text,
)
from geomanip.program.build import transition_note
from geomanip.program.codeform import print_code_program, read_code_program
from geomanip.program.lexer import escape
from geomanip.program.markdown import layout_of, read_answer
from geomanip.program.text import stage_tuple_lines
from tests.program.strategies import programs

G, M, R = StageKind.GRASP, StageKind.MOVE, StageKind.RELEASE
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

INLINE_FORMS = [
    "- Stage {n}: ",
    "Stage {n} Flow Constraint: ",
    "**Flow (stage {n}):** ",
    "After stage {n}: ",
    "* Stage {n} flow: ",
    "1. Stage {n} — ",
    "Flow constraint for stage {n}: ",
    "- **Stage {n}** (flow): ",
]
LABEL_FORMS = ["**Stage {n} flow constraints:**", "#### Stage {n}", "Stage {n}'s flow:"]


def _nameless(p: TaskProgram) -> TaskProgram:
    return dataclasses.replace(p, stages=tuple(dataclasses.replace(s, name="") for s in p.stages))


def print_trailing_flows(p: TaskProgram, forms: list[int], intro: str) -> str:
    """``p`` with every flow constraint in a section after the stages, each naming its stage
    in one of :data:`INLINE_FORMS` / :data:`LABEL_FORMS` (``forms[i]`` picks stage i's)."""
    lines = ["Here is the decomposition.", ""]
    if p.task:
        lines.append(f'- "{escape(p.task)}":')
    flows: list[str] = []
    for n, s in enumerate(p.stages, start=1):
        lines.append(f'  - "{escape(s.name)}" stage: (stage {n})')
        own = stage_tuple_lines(s, with_flow=False)
        lines += [f"    - {t}" for t in own]
        if s.flow is None:
            continue
        flow = stage_tuple_lines(dataclasses.replace(s, subgoals=(), paths=(), kind=M,
                                                     grasp_target=None))[-1]  # fmt: skip
        k = forms[n - 1] % (len(INLINE_FORMS) + len(LABEL_FORMS))
        if k < len(INLINE_FORMS) or not own:
            flows.append(INLINE_FORMS[k % len(INLINE_FORMS)].format(n=n) + flow)
        else:
            flows += [LABEL_FORMS[k - len(INLINE_FORMS)].format(n=n), flow]
    return "\n".join([*lines, "", intro, *flows, "", "That completes the task."]) + "\n"


@st.composite
def _trailing(draw: st.DrawFn) -> tuple[TaskProgram, str]:
    p = draw(programs)
    forms = draw(st.lists(st.integers(0, 100), min_size=len(p.stages), max_size=len(p.stages)))
    intro = draw(st.sampled_from(["### Flow constraints", "**Flow control:**", "Flows:", ""]))
    return p, print_trailing_flows(p, forms, intro)


@SETTINGS
@given(_trailing())
def test_flows_printed_at_the_end_read_back_under_their_stages(
    case: tuple[TaskProgram, str],
) -> None:
    p, answer = case
    reading = read_answer(answer)
    assert reading.programs == (p,)
    moved = any(s.flow is not None for s in p.stages[:-1])
    assert (reading.layout == "trailing-flows") == moved


@SETTINGS
@given(programs, st.sampled_from(["Stage {n} to Stage {m}: ", "- Stage {n} → {m}: ",
                                  "**Stage {n} -> Stage {m}:** "]))  # fmt: skip
def test_transitions_at_the_end_put_the_target_in_the_note(p: TaskProgram, form: str) -> None:
    lines = []
    flows = []
    for n, s in enumerate(p.stages, start=1):
        lines.append(f'- "{escape(s.name)}" stage: (stage {n})')
        lines += [f"  - {t}" for t in stage_tuple_lines(s)]
        if s.flow is not None and (s.subgoals or s.paths or s.kind is not M):
            lines.pop()
            flows.append(form.format(n=n, m=n + 1) + stage_tuple_lines(s)[-1])
    expected = [
        s.flow
        if s.flow is None or not (s.subgoals or s.paths or s.kind is not M)
        else FlowConstraint(s.flow.condition, transition_note(n + 1, s.flow.note))
        for n, s in enumerate(p.stages, start=1)
    ]
    got = extract_program("\n".join([*lines, "", "## Transitions", *flows]) + "\n")
    assert [s.flow for s in got.stages] == expected


@SETTINGS
@given(programs, st.booleans(), st.booleans())
def test_code_form_reads_back_the_program_without_names(
    p: TaskProgram, fenced: bool, grasp_docstrings: bool
) -> None:
    answer = print_code_program(p, fenced=fenced, grasp_docstrings=grasp_docstrings)
    reading = read_answer(answer, task=p.task)
    assert reading.layout == "code"
    assert reading.programs == (_nameless(p),)


@SETTINGS
@given(programs)
def test_json_answers_in_a_fence_or_bare_read_back(p: TaskProgram) -> None:
    body = to_json_text(p)
    for answer in (body, f"Here is the program:\n```json\n{body}```\nDone.\n"):
        reading = read_answer(answer)
        assert reading.layout == "json"
        assert reading.programs == (p,)


@SETTINGS
@given(programs)
def test_program_followed_by_its_cost_code_reads_the_tuples_once(p: TaskProgram) -> None:
    answer = print_program(p) + "\nAnd the cost functions:\n" + print_code_program(p)
    assert extract_program(answer) == p


# ------------------------------------------------------------- trailing flows, by example

STAGES = """### Stage 1: Grasp the ball
- <"grasp", "the body of the ball">

### Stage 2: Move above the hoop
- <"sub-goal constraints", "the center of the body of the ball", "the center of the rim of the hoop", "the center of the body of the ball is directly above the center of the rim of the hoop by 10 cm">

### Stage 3: Release
- <"release">
"""


def test_stage_n_to_stage_m_is_stage_n_flow_with_target_in_note() -> None:
    answer = (
        STAGES
        + '\n### Flow constraints\nStage 1 to Stage 2: <"flow constraints", "the ball is grasped">\n'
    )
    p = extract_program(answer)
    assert p.stages[0].flow == FlowConstraint("the ball is grasped", "go to stage 2")
    assert p.stages[2].flow is None
    assert layout_of(answer) == "trailing-flows"


def test_transition_label_line_and_bullet_with_branch_note() -> None:
    answer = STAGES + (
        "\n## Flow\n**Stage 2 → Stage 3**\n"
        '<"flow constraints", "the ball is above the hoop">\n'
        '- Stage 3: <"flow constraints", "the ball is grasped"> (go to stage 4 if satisfied; '
        "go to stage 1 if not)\n"
    )
    p = extract_program(answer)
    assert p.stages[1].flow == FlowConstraint(
        "the ball is above the hoop", "go to stage 3"
    )
    assert p.stages[2].flow == FlowConstraint(
        "the ball is grasped", "go to stage 4 if satisfied; go to stage 1 if not"
    )


@pytest.mark.parametrize(
    "prefix",
    ["Stage 2 Flow Constraint: ", "**Flow (stage 2):** ", "After stage 2: ", "- Stage 2: ",
     "Stage 2 – flow: ", "Transition from stage 2 to stage 3: ", "| Stage 2 | ",
     "Stage 2 ➝ Stage 3: "],
)  # fmt: skip
def test_every_inline_form_names_stage_two(prefix: str) -> None:
    answer = (
        STAGES
        + f'\nFlow constraints:\n{prefix}<"flow constraints", "the ball is above the hoop">\n'
    )
    p = extract_program(answer)
    assert [s.flow is not None for s in p.stages] == [False, True, False]
    assert (
        p.stages[1].flow is not None and p.stages[1].flow.condition == "the ball is above the hoop"
    )


def test_trailing_path_constraint_naming_its_stage_joins_it() -> None:
    answer = STAGES + (
        '\nStage 2 path constraints: <"path constraints", "the center of the body of the ball", '
        '"the center of the body of the ball stays above the table">\n'
    )
    p = extract_program(answer)
    assert [len(s.paths) for s in p.stages] == [0, 1, 0]


def test_flow_naming_no_stage_stays_under_its_stage() -> None:
    answer = STAGES.replace(
        '- <"release">', '- <"release">\n- <"flow constraints", "the ball is in the hoop">'
    )
    p = extract_program(answer)
    assert p.stages[2].flow == FlowConstraint("the ball is in the hoop")
    assert layout_of(answer) == "markdown"


def test_stage_without_numbers_is_resolved_by_position() -> None:
    answer = (
        '**Pick up the mug**\n- <"grasp", "the handle of the mug">\n**Lift the mug**\n'
        '- <"sub-goal constraints", "the center of the body of the mug", "it is 10 cm higher">\n'
        '\nAfter stage 2: <"flow constraints", "the mug is lifted">\n'
    )
    assert extract_program(answer).stages[1].flow == FlowConstraint("the mug is lifted")


def test_two_flows_for_one_stage_is_an_error_at_the_second() -> None:
    answer = STAGES + (
        '\nStage 1 to Stage 2: <"flow constraints", "a">\n'
        'Stage 1 Flow Constraint: <"flow constraints", "b">\n'
    )
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert "at most one" in str(info.value) and "stage 1" in str(info.value)
    assert (info.value.line, info.value.column) == (11, 26)


def test_a_stage_that_does_not_exist_is_an_error_naming_the_valid_ones() -> None:
    answer = STAGES + '\nStage 5 to Stage 6: <"flow constraints", "a">\n'
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert "stage 5" in str(info.value) and "1, 2, 3" in str(info.value)
    assert (info.value.line, info.value.column) == (10, 1)
    assert info.value.expected


def test_transition_note_keeps_a_note_that_names_a_stage() -> None:
    assert transition_note(2, None) == "go to stage 2"
    assert transition_note(2, "checked visually") == "go to stage 2"
    assert transition_note(2, "go to stage 3 if not") == "go to stage 3 if not"


def test_a_named_stage_already_written_is_a_reference_and_a_new_one_a_header() -> None:
    answer = STAGES + '\nStage 1 – Grasp the ball: <"flow constraints", "the ball is held">\n'
    assert extract_program(answer).stages[0].flow == FlowConstraint("the ball is held")
    compact = (
        'Stage 1 (grasp the ball): <"grasp", "the body of the ball">; <"sub-goal constraints", "up">\n'
        'Stage 2 (release): <"release">\n\nStage 1 Flow Constraint: <"flow constraints", "held">\n'
    )
    p = extract_program(compact)
    assert [(s.name, s.kind) for s in p.stages] == [("grasp the ball", G), ("release", R)]
    assert p.stages[0].flow == FlowConstraint("held") and len(p.stages[0].subgoals) == 1


def test_bold_release_without_colon_is_a_stage_name() -> None:
    answer = (
        '1. **Grasp the ball**\n   - <"grasp", "the body of the ball">\n'
        '2. **Release**\n   - <"release">\n'
    )
    assert [s.kind for s in extract_program(answer).stages] == [G, R]


def test_plan_of_marked_names_does_not_turn_a_later_stage_header_into_a_label() -> None:
    answer = (
        "Plan:\n- Stage 1: grasp\n- Stage 2: lift\n\n"
        '### Stage 1\n- <"grasp", "the body of the cup">\n'
        '### Stage 2\n- <"sub-goal constraints", "the center of the body of the cup", "10 cm up">\n'
    )
    assert [s.kind for s in extract_program(answer).stages] == [G, M]


# ------------------------------------------------------------------ code form, by example

PAPER_STYLE = '''Sure, here is the code.

### <stage constraints splitter> ###
### stage 1 sub-goal constraints
def stage_1_subgoal_constraint1():
  """constraints: <"grasp", "the body of the banana"> """
    return grasp("the body of the banana")

### <stage constraints splitter> ###
### stage 2 sub-goal constraints
def stage_2_subgoal_constraint1():
    """constraints: <"sub-goal constraints", "the center of the body of the banana", "the center of the body of the plate", "the center of the body of the banana is directly above the center of the body of the plate by 10cm"> (for placing)"""
    pc1 = get_point_cloud("the body of the banana", -1)
    return cost

## <"flow constraints", "the banana is above the plate">
def stage_2_flow_constraint1():
  while True:
    answer = query_GPT("Is the banana above the plate?")
    if answer.strip().lower() == "yes":
      return 3
    else:
      return 2

### <stage constraints splitter> ###
def stage_3_subgoal_constraint1():
    """constraints: <"release"> """
    release()
    return

object_to_segment = ["the body of the banana",
   "the body of the plate"]
That's all.
'''


def test_paper_style_unfenced_code_after_prose() -> None:
    reading = read_answer(PAPER_STYLE, task="put the banana on the plate")
    assert reading.layout == "code"
    (p,) = reading.programs
    assert p.task == "put the banana on the plate"
    assert [s.kind for s in p.stages] == [G, M, R]
    assert p.stages[0].grasp_target == PartRef("body", "banana")
    assert p.stages[1].subgoals[0].note == "for placing"
    assert p.stages[1].subgoals[0].refs[1] == GeometricRef("center", "body", "plate")
    # the flow tuple is in a comment above the function; its returns give the note
    assert p.stages[1].flow == FlowConstraint(
        "the banana is above the plate",
        "go to stage 3 if satisfied; go to stage 2 if not satisfied",
    )


FENCED_CODE = '''I will write the cost functions.

```python
import numpy as np

def stage_1_subgoal_constraint1():
    return grasp("the handle of the drawer")

def stage_2_subgoal_constraint1():
    """constraints: <"subgoal constraint", "the center of the handle of the drawer",
    "the center of the handle of the drawer moves backwards by 20 cm">"""
    return 0.0

def stage_2_path_constraint1():
    """constraints: <"sub-goal constraints", "the heading direction of the handle of the drawer",
    "the heading direction of the handle of the drawer remains unchanged">"""
    return 0.0

def stage_2_flow_constraints():
    """constraints: <"flow constraints", "the drawer is open">"""
    return 3 if query_vlm("Is the drawer open?") != "no" else 2

def stage_3_subgoal_constraint1():
    release()
```
'''


def test_fenced_code_grasp_from_call_kind_from_name_and_ifexp_note() -> None:
    p = extract_program(FENCED_CODE)
    assert [s.kind for s in p.stages] == [G, M, R]
    assert p.stages[0].grasp_target == PartRef("handle", "drawer")
    assert len(p.stages[1].subgoals) == 1 and len(p.stages[1].paths) == 1  # name wins
    assert p.stages[1].flow == FlowConstraint(
        "the drawer is open", "go to stage 3 if satisfied; go to stage 2 if not satisfied"
    )


def test_placeholder_names_take_their_stage_from_the_splitters() -> None:
    answer = (
        "```\n### <stage constraints splitter> ###\ndef stage_?_subgoal_constraint1():\n"
        '    """constraints: <"grasp", "the body of the cube">"""\n'
        "### <stage constraints splitter> ###\ndef stage_?_subgoal_constraint1():\n"
        '    """constraints: <"sub-goal constraints", "the center of the body of the cube", '
        '"up by 5 cm">"""\n    return cost\n```\n'
    )
    p = extract_program(answer)
    assert [s.kind for s in p.stages] == [G, M]


def test_code_that_does_not_parse_falls_back_to_the_docstring_scan() -> None:
    broken = FENCED_CODE.replace("    return 0.0\n", "    return cost(((\n", 1)
    p = extract_program(broken)
    assert [len(s.subgoals) for s in p.stages] == [0, 1, 0]


def test_stage_function_without_a_tuple_is_an_error_at_its_def() -> None:
    answer = "```python\ndef stage_1_subgoal_constraint1():\n    return np.linalg.norm(x)\n```\n"
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert (info.value.line, info.value.column) == (2, 1)
    assert "stage_1_subgoal_constraint1" in str(info.value) and info.value.expected


def test_a_gap_in_the_stage_numbers_is_an_error() -> None:
    answer = FENCED_CODE.replace("stage_3_", "stage_4_")
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert "stage 3 has no function" in str(info.value) and info.value.line > 0


def test_malformed_tuple_in_a_docstring_reports_its_place_in_the_answer() -> None:
    answer = FENCED_CODE.replace(
        '<"flow constraints", "the drawer is open">', '<"flow constraints", the drawer>'
    )
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert info.value.line == 20 and info.value.column > 1


def test_read_code_program_is_never_executing_the_code(tmp_path: object) -> None:
    answer = (
        "```python\nimport os\nos.remove('/definitely/not/here')\n"
        'def stage_1_subgoal_constraint1():\n    """<"release">"""\n'
        "    raise SystemExit(3)\n```\n"
    )
    assert read_code_program(answer).stages[0].kind is R


# ------------------------------------------------------------------------- JSON answers


def test_invalid_json_in_a_json_fence_is_reported_at_its_line() -> None:
    answer = 'Program:\n```json\n{"task": "x",\n "stages": [}\n```\n'
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert (info.value.line, info.value.column) == (4, 13)


def test_json_against_the_schema_is_reported_at_the_block() -> None:
    answer = 'Program:\n```json\n{"task": "x", "stages": [{"name": "a"}]}\n```\n'
    with pytest.raises(ProgramError) as info:
        extract_program(answer)
    assert info.value.line == 3 and "$.stages[0]" in str(info.value)


def test_json_without_stages_is_not_a_program_and_the_tuples_are_read() -> None:
    answer = '```json\n{"objects": ["the cup"]}\n```\n### Stage 1\n- <"release">\n'
    assert extract_program(answer).stages[0].kind is R


# -------------------------------------------------------------------- Markdown sloppiness

ROBUST = [
    ("numbered bold with (stage N)",
     '1. **Grasp the ball** (stage 1)\n   - <"grasp", "the body of the ball">\n'
     '2. **Lift it** (stage 2)\n   - <"sub-goal constraints", "the center of the body of the ball", "up">\n',
     ["grasp the ball", "lift it"]),
    ("em dash header", 'Stage 1 — grasp\n<"grasp", "the ball">\nStage 2 — lift\n<"sub-goal constraints", "up">\n',
     ["grasp", "lift"]),
    ("unicode minus and figure dash",
     'Stage 1 − grasp\n<"grasp", "the ball">\nStage 2 ‒ lift\n<"sub-goal constraints", "up">\n',
     ["grasp", "lift"]),
    ("heading", '## Stage 1: Grasp\n<"grasp", "the ball">\n## Stage 2: Lift\n<"sub-goal constraints", "up">\n',
     ["grasp", "lift"]),
    ("bold tuples, curly quotes, trailing comma",
     '**Stage 1: Grasp**\n**<“grasp”, “the ball”,>**\n**Stage 2: Lift**\n'
     "- <'path constraint', 'the center of the robot's gripper', 'it stays level',>\n",
     ["grasp", "lift"]),
    ("typos subgoal constraint",
     'Stage 1: Grasp\n<"grasp", "the ball">\nStage 2: Lift\n<"subgoal constraint", "up">\n'
     '<"sub-goal constraints", "higher">\n',
     ["grasp", "lift"]),
]  # fmt: skip


@pytest.mark.parametrize(("answer", "names"), [(a, n) for _, a, n in ROBUST],
                         ids=[i for i, _, _ in ROBUST])  # fmt: skip
def test_sloppy_markdown_reads_the_stages(answer: str, names: list[str]) -> None:
    p = extract_program(answer)
    assert [s.name for s in p.stages] == names
    assert p.stages[0].kind is G and p.stages[1].kind is M


def test_single_quotes_inside_and_the_path_typo() -> None:
    p = extract_program(ROBUST[4][1])
    assert p.stages[1].paths[0].refs == (GeometricRef("center", "body", "robot's gripper"),)


def test_layout_of_names_each_layout() -> None:
    prog = extract_program(STAGES)
    assert layout_of(print_program(prog)) == "text"
    assert layout_of(STAGES) == "markdown"
    assert layout_of(to_json_text(prog)) == "json"
    assert layout_of(print_code_program(prog)) == "code"
    assert layout_of(STAGES + '\nAfter stage 1: <"flow constraints", "a">\n') == "trailing-flows"


_pieces = st.sampled_from(
    ["Stage 1 to Stage 2: ", "After stage 3: ", "**Flow (stage 2):** ", "### Stage 2\n",
     "def stage_1_subgoal_constraint1():\n", "def stage_?_flow_constraints():\n", '    """',
     '"""\n', "    return 3 if x else 2\n", "### <stage constraints splitter> ###\n",
     "```python\n", "```json\n", "```\n", '{"task": "", "stages": []}', "{", "}",
     '<"grasp", "the cup">', '<"flow constraints", "a">', '<"release">', "grasp(\"a\")\n",
     "release()\n", "\n", "  ", "(go to stage 2)", "Stage 1 — x\n"]
)  # fmt: skip
_soup = st.lists(st.one_of(_pieces, st.text(max_size=3)), max_size=30).map("".join)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_soup)
def test_layout_soup_only_raises_program_error_with_a_position(text: str) -> None:
    try:
        extract_programs(text)
    except ProgramError as exc:
        n_lines = text.replace("\r\n", "\n").replace("\r", "\n").count("\n") + 1
        assert 1 <= exc.line <= n_lines and exc.column >= 1 and exc.expected
