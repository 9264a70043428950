"""Terse stage lines: a stage header that is "Stage N" then a quoted name on its own line, or a
numbered / bulleted quoted name (with or without "(stage N)") followed on the same line by the
stage's first tuple. Each reads back the program as printed; and a code-form flow function
without a tuple becomes a flow from its returns when they say it in words, else no flow with
a warning."""

from __future__ import annotations

import dataclasses

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from geomanip.program import FlowConstraint, TaskProgram
from geomanip.program.lexer import escape
from geomanip.program.markdown import read_answer
from geomanip.program.text import stage_tuple_lines
from tests.program.strategies import programs

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

_NAMES = ["grasp ball", "lift", "move over hoop", "close gripper", "push lever left", "let go",
          "go above button"]

LAYOUTS = {
    "own line": lambda n, name: (f'Stage {n} "{name}":', False),
    "numbered inline": lambda n, name: (f'{n}. "{name}": ', True),
    "bulleted marked inline": lambda n, name: (f'- "{name}" (stage {n}): ', True),
    "stage dash inline": lambda n, name: (f'Stage {n} - "{name}": ', True),
}


def _named(p: TaskProgram, data: st.DataObject) -> TaskProgram:
    names = data.draw(st.lists(st.sampled_from(_NAMES), min_size=len(p.stages), max_size=len(p.stages)))
    stages = tuple(dataclasses.replace(s, name=n) for s, n in zip(p.stages, names, strict=True))
    return dataclasses.replace(p, task="", stages=stages)


def _terse(p: TaskProgram, layout: str) -> str:
    out = ["Stages:"]
    for n, s in enumerate(p.stages, start=1):
        head, inline = LAYOUTS[layout](n, escape(s.name))
        tuples = stage_tuple_lines(s)
        if inline:
            out.append(head + tuples[0])
            out += ["   " + t for t in tuples[1:]]
        else:
            out.append(head)
            out += tuples
    return "\n".join(out) + "\n"


@SETTINGS
@given(programs, st.data(), st.sampled_from(sorted(LAYOUTS)))
def test_terse_stage_lines_read_back_the_program(p: TaskProgram, data: st.DataObject, layout: str) -> None:
    """Every terse layout of a printed program reads back that program."""
    assume(all(stage_tuple_lines(s) for s in p.stages))
    p = _named(p, data)
    assert read_answer(_terse(p, layout)).programs == (p,)


def test_a_quoted_item_under_a_stage_marker_header_is_not_a_stage() -> None:
    """'- "grasp the ball": <…>' under '## Stage 1: grasp' stays inside stage 1."""
    answer = ('## Stage 1: grasp\n- "hold it": <"grasp", "the body of the ball">\n'
              '## Stage 2: let go\n- <"release">\n')
    (prog,) = read_answer(answer).programs
    assert [s.name for s in prog.stages] == ["grasp", "let go"]


def test_a_tuple_type_word_before_a_tuple_is_no_stage_header() -> None:
    """'- "grasp": <"grasp", …>' inside a quoted stage is a label, not a second stage."""
    answer = ('- "pick the ball" stage: (stage 1)\n  - "grasp": <"grasp", "the body of the ball">\n'
              '- "let go" stage: (stage 2)\n  - <"release">\n')
    (prog,) = read_answer(answer).programs
    assert [s.name for s in prog.stages] == ["pick the ball", "let go"]


_CODE = '''```python
def stage_1_subgoal_constraint1():
    """constraints: <"grasp", "the body of the ball">"""
    return grasp("the body of the ball")

def stage_1_flow_constraints():
{flow}

def stage_2_subgoal_constraint1():
    """constraints: <"release">"""
    release()
```
'''


def test_a_code_flow_without_a_tuple_and_a_lone_return_is_a_go_to() -> None:
    reading = read_answer(_CODE.format(flow="    return 2"))
    assert reading.programs[0].stages[0].flow == FlowConstraint("go to stage 2", None)
    assert reading.warnings == ()


def test_a_code_flow_on_a_declarative_call_is_that_condition_with_its_branch_note() -> None:
    flow = ('    if is_satisfied("the ball is grasped"):\n        return 2\n    return 1')
    reading = read_answer(_CODE.format(flow=flow))
    assert reading.programs[0].stages[0].flow == FlowConstraint(
        "the ball is grasped", "go to stage 2 if satisfied; go to stage 1 if not satisfied")


def test_a_code_flow_whose_test_is_code_gives_no_flow_and_a_warning() -> None:
    """A numeric test cannot be put in words: the stage has no flow, the reading says so."""
    flow = ("    h = get_point_cloud('the body of the ball', -1)\n"
            "    if np.mean(h, axis=0)[2] > 0.08:\n        return 2\n    return 1")
    reading = read_answer(_CODE.format(flow=flow))
    prog = reading.programs[0]
    assert [s.flow for s in prog.stages] == [None, None]
    assert len(reading.warnings) == 1 and "stage_1_flow_constraints" in reading.warnings[0]


def test_a_question_to_the_model_is_no_condition_text() -> None:
    flow = '    return 2 if query_vlm("Is the ball grasped?") == "yes" else 1'
    reading = read_answer(_CODE.format(flow=flow))
    assert reading.programs[0].stages[0].flow is None and len(reading.warnings) == 1
