"""Tests for reading flow constraints into typed flows."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from geomanip.errors import FlowError
from geomanip.execution.flow import (
    ACCEPTED_FORMS,
    STAGE_SUCCEEDED,
    Branch,
    End,
    Goto,
    Next,
    RepeatN,
    RepeatUntil,
    flow_conditions,
    flow_targets,
    is_end,
    parse_flow,
    program_flows,
)
from geomanip.program.ir import FlowConstraint, Stage, StageKind, TaskProgram


def parse(condition: str, note: str | None = None, *, stage: int = 3, count: int = 6, names=()):
    return parse_flow(
        FlowConstraint(condition, note), stage=stage, stage_count=count, stage_names=names
    )


# Every flow phrasing of the paper's appendix (prompts, examples and the control-flow chapter),
# with the stage that carries it and the flow it must mean.
APPENDIX = [
    # Teapot example, stage 3 (read literally, see the module docstring).
    (
        "the cup is filled with water",
        "go to stage 3 if satisfied; goto stage 4 if not satisfied",
        3,
        Branch("the cup is filled with water", 3, 4),
    ),
    # Orbiting example.
    ("repeat this stage for 12 times (360 degrees in total)", None, 3, RepeatN(12, 3)),
    ("repeat this stage 12 times", None, 2, RepeatN(12, 2)),
    # Chapter 3: repetition control flow.
    (
        "Repeat this stage until the box reaches the table edge",
        None,
        2,
        RepeatUntil("the box reaches the table edge", 2, 3),
    ),
    ("the cup is filled with water", None, 2, RepeatUntil("the cup is filled with water", 2, 3)),
    ("repeat this stage 5 times", None, 4, RepeatN(5, 4)),  # "repeat this stage N times", N=5
    # Loop-in-a-loop example, stages 3 and 4.
    (
        "condition",
        "go to stage 3 if satisfied; goto stage 4 if not satisfied",
        3,
        Branch("condition", 3, 4),
    ),
    (
        "condition",
        "go to stage 3 if satisfied; goto stage 5 if not satisfied",
        4,
        Branch("condition", 3, 5),
    ),
    # The scheme prompt's template, "(goto stage ? if satisfied; goto stage ? if not satisfied)".
    (
        "condition",
        "(goto stage 1 if satisfied; goto stage 2 if not satisfied)",
        2,
        Branch("condition", 1, 2),
    ),
]


@pytest.mark.parametrize(("condition", "note", "stage", "expected"), APPENDIX)
def test_every_appendix_phrasing_parses_to_its_meaning(condition, note, stage, expected):
    assert parse(condition, note, stage=stage) == expected


def test_task_decomposition_example_names_the_repeated_stage():
    """ "flow control: repeat 'tilting teapot' until the cup if filled" names a stage by name."""
    names = ("grasp teapot", "align teapot with cup opening", "tilting teapot", "flow", "place")
    flow = parse("repeat 'tilting teapot' until the cup if filled", stage=4, count=5, names=names)
    assert flow == RepeatUntil("the cup if filled", start=3, exit=5)
    with pytest.raises(FlowError, match="'align teapot with cup opening' \\(stage 2\\)"):
        parse("repeat 'tilt the pot' until the cup is filled", stage=4, count=5, names=names)


@pytest.mark.parametrize(
    ("condition", "note", "expected"),
    [
        ("repeat stage 2 for 3 times", None, RepeatN(3, 2)),
        ("repeat stages 2 to 3 for 4 times", None, RepeatN(4, 2)),
        ("Repeat this stage twelve times.", None, RepeatN(12, 3)),
        ("repeat this stage twice", None, RepeatN(2, 3)),
        ("repeat the stage for 1 time", None, RepeatN(1, 3)),
        (
            "the cup is filled",
            "(go to stage 3 if satisfied; repeat stage 2 if not)",
            Branch("the cup is filled", 3, 2),
        ),
        ("the cup is filled", "goto stage 5 if not satisfied", Branch("the cup is filled", 4, 5)),
        ("the cup is filled", "go to stage 1 if satisfied", Branch("the cup is filled", 1, 4)),
        (
            "the cup is filled",
            "if satisfied, go to stage 5, otherwise repeat this stage",
            Branch("the cup is filled", 5, 3),
        ),
        (
            "the cup is filled",
            "repeat this stage if not satisfied, else go to the next stage",
            Branch("the cup is filled", 4, 3),
        ),
        (
            "the cup is filled",
            "go to stage 5 if true and go to stage 2 if false",
            Branch("the cup is filled", 5, 2),
        ),
        (
            "the cup is filled (go to stage 5 if satisfied; goto stage 1 if not satisfied)",
            None,
            Branch("the cup is filled", 5, 1),
        ),
        (
            "repeat this stage until the drawer is open, then go to stage 6",
            None,
            RepeatUntil("the drawer is open", 3, 6),
        ),
        ("repeat stage 1 until the drawer is open", None, RepeatUntil("the drawer is open", 1, 4)),
        ("go to stage 1", None, Goto(1)),
        ("Goto the next stage", None, Goto(4)),
    ],
)
def test_other_phrasings(condition, note, expected):
    assert parse(condition, note) == expected


def test_no_flow_constraint_is_next():
    assert parse_flow(None, stage=2, stage_count=3) == Next()
    assert flow_targets(Next(), 2) == (3,)


def test_missing_branch_means_next_stage_and_last_stage_next_is_end():
    flow = parse("the cup is filled", "go to stage 2 if not satisfied", stage=4, count=4)
    assert flow == Branch("the cup is filled", if_true=5, if_false=2)
    assert is_end(flow.if_true, 4)
    assert not is_end(flow.if_false, 4)


def test_unreadable_flow_lists_the_accepted_forms():
    with pytest.raises(FlowError) as info:
        parse("the cup is filled", "maybe go somewhere")
    message = str(info.value)
    assert "stage 3" in message and "maybe go somewhere" in message
    for form in ACCEPTED_FORMS:
        assert form in message


@pytest.mark.parametrize(
    ("condition", "note"),
    [
        ("repeat this stage N times", None),  # the template itself, with no number
        ("repeat this stage many times", None),
        ("go to stage two please", None),
        ("", None),
        ("the cup is filled", "if satisfied"),  # a polarity without an action
    ],
)
def test_unreadable_phrasings_raise(condition, note):
    with pytest.raises(FlowError, match="accepted forms"):
        parse(condition, note)


@pytest.mark.parametrize(
    ("condition", "note", "bad"),
    [
        ("go to stage 8", None, 8),
        ("go to stage 0", None, 0),
        ("repeat stage 9 for 2 times", None, 9),
        ("c", "go to stage 8 if satisfied; goto stage 2 if not satisfied", 8),
        ("c", "go to stage 1 if satisfied; repeat stage 12 if not", 12),
        ("repeat this stage until c, then go to stage 10", None, 10),
        ("c (go to stage 8 if satisfied)", None, 8),
    ],
)
def test_targets_outside_the_program_raise_naming_the_range(condition, note, bad):
    with pytest.raises(
        FlowError, match=f"stage {bad}, which does not exist; valid stages are 1..6"
    ):
        parse(condition, note)


def test_explicit_stage_past_the_end_is_rejected_even_on_the_last_stage():
    """ "the next stage" of the last stage ends the program, but "stage 6" of 4 is a typo."""
    assert parse("c", "go to stage 1 if not satisfied", stage=4, count=4).if_true == 5
    with pytest.raises(FlowError, match=r"valid stages are 1\.\.4 \(or stage 5, one past the last"):
        parse("c", "go to stage 6 if satisfied", stage=4, count=4)


@pytest.mark.parametrize(
    "condition, note",
    [
        ("c", "go to stage 4 if satisfied; go to stage 2 if not satisfied"),
        ("c (go to stage 4 if satisfied; go to stage 3 if not satisfied)", None),
        ("repeat until c", "go to stage 4 if satisfied; go to stage 3 if not satisfied"),
        ("repeat this stage until c, then go to stage 4", None),
        ("Stage 3 to Stage 4: c", None),
    ],
)
def test_a_stage_one_past_the_last_is_the_end_of_the_program(condition, note):
    """ "stage N+1" of an N-stage program (a model numbering past its last stage) is the end:
    accepted, no error, and the branch that names it ends the program."""
    flow = parse(condition, note, stage=3, count=3)
    assert isinstance(flow, Branch | RepeatUntil)
    targets = flow_targets(flow, 3)
    assert any(is_end(t, 3) for t in targets) and all(1 <= t <= 4 for t in targets)


def test_an_unconditional_go_to_one_past_the_last_stage_is_end_and_remembers_the_number():
    """ "go to stage 4" on stage 3 of 3 is End (equal to "end the task"), and says what was
    written; "go to stage 5" is an error that lists the valid stages."""
    flow = parse("go to stage 4", stage=3, count=3)
    assert flow == End() and isinstance(flow, End) and flow.written == 4
    assert "stage 4" in flow.describe()
    assert parse("end the task", stage=3, count=3).written is None  # type: ignore[union-attr]
    with pytest.raises(FlowError, match=r"names stage 5, which does not exist; valid stages are 1\.\.3"):
        parse("go to stage 5", stage=3, count=3)


def test_invalid_repeats_raise():
    with pytest.raises(FlowError, match="must be ≥ 1"):
        parse("repeat this stage 0 times")
    with pytest.raises(FlowError, match="comes after it"):
        parse("repeat stage 5 for 2 times", stage=3)
    with pytest.raises(FlowError, match="must end at the stage that carries it"):
        parse("repeat stages 1 to 2 for 2 times", stage=3)
    with pytest.raises(FlowError, match="twice"):
        parse("c", "go to stage 1 if satisfied; go to stage 2 if satisfied")
    with pytest.raises(FlowError, match="does not exist; valid stages are 1..6"):
        parse_flow(None, stage=7, stage_count=6)


def test_program_flows_reads_every_stage_in_order():
    program = TaskProgram(
        "orbit then pour",
        (
            Stage("grasp", StageKind.GRASP),
            Stage("orbit", StageKind.MOVE, flow=FlowConstraint("repeat this stage 12 times")),
            Stage(
                "pour",
                StageKind.MOVE,
                flow=FlowConstraint(
                    "the cup is filled", "go to stage 4 if satisfied; goto stage 3 if not satisfied"
                ),
            ),
            Stage("release", StageKind.RELEASE),
        ),
    )
    assert program_flows(program) == (
        Next(),
        RepeatN(12, 2),
        Branch("the cup is filled", 4, 3),
        Next(),
    )


_GO = st.sampled_from(["go to stage {k}", "goto stage {k}", "Go To Stage {k}", "jump to stage {k}"])
_YES = st.sampled_from(
    ["if satisfied", "if true", "if yes", "if it is satisfied", "when satisfied"]
)
_NO = st.sampled_from(["if not satisfied", "if not", "if false", "if unsatisfied", "if no"])
_SEP = st.sampled_from(["; ", ", ", " ; "])


@given(
    count=st.integers(2, 30),
    data=st.data(),
    go_t=_GO,
    go_f=_GO,
    yes=_YES,
    no=_NO,
    sep=_SEP,
    false_first=st.booleans(),
    before=st.booleans(),
)
def test_branch_notes_parse_to_their_targets(
    count, data, go_t, go_f, yes, no, sep, false_first, before
):
    """Any phrasing of a two-branch note gives exactly the two targets written, in any order."""
    stage = data.draw(st.integers(1, count))
    t = data.draw(st.integers(1, count))
    f = data.draw(st.integers(1, count))
    clause_t = f"{yes} {go_t.format(k=t)}" if before else f"{go_t.format(k=t)} {yes}"
    clause_f = f"{no} {go_f.format(k=f)}" if before else f"{go_f.format(k=f)} {no}"
    note = sep.join([clause_f, clause_t] if false_first else [clause_t, clause_f])
    flow = parse_flow(FlowConstraint("the cup is filled", note), stage=stage, stage_count=count)
    assert flow == Branch("the cup is filled", t, f)


@given(
    n=st.integers(1, 500),
    stage=st.integers(1, 9),
    form=st.sampled_from(
        [
            "repeat this stage {n} times",
            "repeat this stage for {n} times",
            "repeat this stage for {n} times (remark {n})",
            "REPEAT THE STAGE {n} TIMES.",
        ]
    ),
)
def test_repeat_counts_are_read_exactly(n, stage, form):
    flow = parse_flow(FlowConstraint(form.format(n=n)), stage=stage, stage_count=9)
    assert flow == RepeatN(n, stage)


# The wider grammar (issue 7): what models write. Stage 3 of 6 unless said otherwise.
WIDER = [
    # Retry: a retry on its own waits for the stage to succeed.
    ("retry stage 1", None, RepeatUntil(STAGE_SUCCEEDED, 1, 4)),
    ("retry this stage", None, RepeatUntil(STAGE_SUCCEEDED, 3, 4)),
    ("Retry.", None, RepeatUntil(STAGE_SUCCEEDED, 3, 4)),
    ("try again from stage 2", None, RepeatUntil(STAGE_SUCCEEDED, 2, 4)),
    ("retry stage 2 up to 3 times", None, RepeatUntil(STAGE_SUCCEEDED, 2, 4, limit=3)),
    # End.
    ("end task", None, End()),
    ("End the task.", None, End()),
    ("finish", None, End()),
    ("stop", None, End()),
    ("done", None, End()),
    ("task complete", None, End()),
    ("the task is complete", None, End()),
    # Go to, in every verb.
    ("go to stage 2 after closing the gripper", None, Goto(2)),
    ("after closing the gripper, go to stage 5", None, Goto(5)),
    ("proceed to stage 5", None, Goto(5)),
    ("move on to the next stage", None, Goto(4)),
    ("continue to stage 4", None, Goto(4)),
    ("return to stage 1", None, Goto(1)),
    ("back to stage 2", None, Goto(2)),
    ("advance to stage 6", None, Goto(6)),
    ("next stage", None, Goto(4)),
    ("continue", None, Goto(4)),
    # If-clauses in the condition text.
    (
        "if the ball is grasped, go to stage 4; otherwise go to stage 1",
        None,
        Branch("the ball is grasped", 4, 1),
    ),
    (
        "go to stage 5 if the ball is grasped, else repeat stage 1",
        None,
        Branch("the ball is grasped", 5, 1),
    ),
    (
        "If the ball is grasped then go to stage 5 else retry stage 2",
        None,
        Branch("the ball is grasped", 5, 2),
    ),
    ("if the ball is not grasped, retry stage 1", None, Branch("the ball is not grasped", 1, 4)),
    (
        "if the handle is fully pressed, end the task; otherwise repeat this stage",
        None,
        Branch("the handle is fully pressed", 7, 3),
    ),
    (
        "if the drawer, which is red, is open, proceed to stage 5. Otherwise, go back to stage 2",
        None,
        Branch("the drawer, which is red, is open", 5, 2),
    ),
    ("go to stage 5 when the ball is grasped", None, Branch("the ball is grasped", 5, 4)),
    # Waiting for a condition: forward targets repeat this stage until it holds.
    ("go to stage 5 once the ball is grasped", None, RepeatUntil("the ball is grasped", 3, 5)),
    ("go to stage 1 once the ball is dropped", None, Branch("the ball is dropped", 1, 4)),
    # Bounded repeats.
    (
        "repeat until the ball is grasped (max 3 times)",
        None,
        RepeatUntil("the ball is grasped", 3, 4, limit=3),
    ),
    (
        "repeat this stage until the handle is pressed, at most five times",
        None,
        RepeatUntil("the handle is pressed", 3, 4, limit=5),
    ),
    ("until the ball is grasped", None, RepeatUntil("the ball is grasped", 3, 4)),
    ("wait until the door is open", None, RepeatUntil("the door is open", 3, 4)),
    # A bare condition keeps the paper's "repeat until" reading; a leading "if" is dropped.
    ("if the ball is grasped", None, RepeatUntil("the ball is grasped", 3, 4)),
    ("the ball is grasped (maximum 2 attempts)", None, RepeatUntil("the ball is grasped", 3, 4, 2)),
    # Transition notes: flows gathered in a trailing section.
    ("the ball is grasped", "Stage 3 to Stage 4", RepeatUntil("the ball is grasped", 3, 4)),
    ("the ball is grasped", "go to stage 5", RepeatUntil("the ball is grasped", 3, 5)),
    ("the ball is dropped", "go to stage 1", Branch("the ball is dropped", 1, 4)),
    ("the ball is in the hoop", "end the task", RepeatUntil("the ball is in the hoop", 3, 7)),
    ("Stage 3 to Stage 4: the ball is grasped", None, RepeatUntil("the ball is grasped", 3, 4)),
    ("go to stage 4 after closing the gripper", "Stage 3 to Stage 4", Goto(4)),
    # A note beside a complete flow is a remark.
    ("repeat this stage 3 times", "go on afterwards", RepeatN(3, 3)),
]


@pytest.mark.parametrize(("condition", "note", "expected"), WIDER)
def test_wider_grammar_reads_what_models_write(condition, note, expected):
    """Every phrasing of the wider grammar parses to its documented meaning."""
    assert parse(condition, note) == expected


def test_every_accepted_form_is_documented_and_tested():
    """Each accepted-form group (ACCEPTED_FORMS) has at least one example in the tests above
    whose text contains the form's leading words."""
    examples = " | ".join(
        f"{c} {n or ''}".lower() for c, n, _ in WIDER + [(a[0], a[1], None) for a in APPENDIX]
    )
    for form in ACCEPTED_FORMS:
        lead = form.split('"')[1].split()[0].lower()
        assert lead in examples or lead in ("condition",), form


def test_end_flow_targets_no_stage_and_branch_end_is_past_the_last_stage():
    assert flow_targets(End(), 3) == ()
    flow = parse("if the ball is grasped, end the task; otherwise retry this stage", count=3)
    assert flow == Branch("the ball is grasped", 4, 3) and is_end(flow.if_true, 3)


def test_bounds_must_be_positive_and_retry_targets_must_exist():
    with pytest.raises(FlowError, match="≥ 1"):
        parse("repeat until the ball is grasped (max 0 times)")
    with pytest.raises(FlowError, match="stage 9, which does not exist"):
        parse("retry stage 9")
    with pytest.raises(FlowError, match="comes after it"):
        parse("retry stage 5", stage=3)
    with pytest.raises(FlowError, match="stage 8, which does not exist"):
        parse("if the ball is grasped, go to stage 8; otherwise go to stage 1")


def test_flow_conditions_lists_every_condition_a_program_asks():
    program = TaskProgram(
        "t",
        (
            Stage("grasp", StageKind.GRASP, flow=FlowConstraint("retry this stage")),
            Stage("lift", StageKind.MOVE, flow=FlowConstraint("repeat this stage 2 times")),
            Stage("move", StageKind.MOVE,
                  flow=FlowConstraint("if the ball is above the hoop, go to stage 4; "
                                      "otherwise go to stage 2")),
            Stage("release", StageKind.RELEASE, flow=FlowConstraint("end the task")),
        ),
    )
    assert flow_conditions(program) == ((1, STAGE_SUCCEEDED), (3, "the ball is above the hoop"))
