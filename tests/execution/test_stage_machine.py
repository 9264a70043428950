"""Tests for the stage machine: flow semantics, counters, failure and runaway handling."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.errors import FlowError
from geomanip.execution.conditions import ConditionContext, PredicateRegistry, ScriptedCondition
from geomanip.execution.flow import program_flows
from geomanip.execution.stage_machine import (
    MachineTrace,
    RunawayFlowError,
    StageContext,
    StageOutcome,
    loop_intervals,
    run_program,
)
from geomanip.program.ir import FlowConstraint, Stage, StageKind, TaskProgram


def program(*flows: tuple[str, str | None] | None) -> TaskProgram:
    """A program of move stages, one per entry; an entry is (condition, note) or None."""
    return TaskProgram(
        "test",
        tuple(
            Stage(f"stage {i}", StageKind.MOVE, flow=None if f is None else FlowConstraint(*f))
            for i, f in enumerate(flows, 1)
        ),
    )


@dataclass
class Recorder:
    """An executor that does nothing but remember what it was asked (and can fail on request)."""

    fail_at_visit: int | None = None
    contexts: list[StageContext] = field(default_factory=list)

    def __call__(self, number: int, stage: Stage, ctx: StageContext) -> StageOutcome:
        assert stage.name == f"stage {number}"
        self.contexts.append(ctx)
        if ctx.visit == self.fail_at_visit:
            return StageOutcome.fail(f"could not reach the pose of stage {number}", steps=3)
        return StageOutcome.done(steps=10, state={"visit": ctx.visit, "iteration": ctx.iteration})


NO_CONDITIONS = ScriptedCondition({})


def test_plain_program_runs_each_stage_once_in_order():
    rec = Recorder()
    trace = run_program(program(None, None, None), rec, NO_CONDITIONS)
    assert trace.completed and trace.failed_stage is None
    assert trace.sequence == ((1, 1), (2, 1), (3, 1))
    assert [c.came_from for c in rec.contexts] == [None, 1, 2]
    assert trace.steps == 30
    assert trace.visits[-1].next_stage is None


def test_empty_program_completes_with_no_visits():
    trace = run_program(TaskProgram("nothing"), Recorder(), NO_CONDITIONS)
    assert trace == MachineTrace(visits=(), completed=True)


def test_repeat_12_times_executes_exactly_12_times():
    """The orbit: 12 executions of 30 degrees = 360 degrees, not 13."""
    rec = Recorder()
    trace = run_program(
        program(None, ("repeat this stage for 12 times (360 degrees in total)", None), None),
        rec,
        NO_CONDITIONS,
    )
    assert trace.executions(2) == 12
    assert trace.sequence == ((1, 1), *((2, i) for i in range(1, 13)), (3, 1))
    assert [c.iteration for c in rec.contexts if c.stage == 2] == list(range(1, 13))
    assert trace.visits[12].reason == "repeat 12/12 done"


def test_repeat_of_a_multi_stage_body():
    trace = run_program(
        program(None, None, ("repeat stage 2 for 3 times", None), None), Recorder(), NO_CONDITIONS
    )
    assert trace.sequence == ((1, 1), (2, 1), (3, 1), (2, 2), (3, 2), (2, 3), (3, 3), (4, 1))


def test_repeat_until_stops_when_the_scripted_condition_becomes_true():
    cond = ScriptedCondition({"the cup is filled with water": [False, False, False, True]})
    trace = run_program(
        program(None, ("the cup is filled with water", None), None), Recorder(), cond
    )
    assert trace.stages == (1, 2, 2, 2, 2, 3)
    assert cond.asked("the cup is filled with water") == 4
    assert trace.visits[-2].reason == "until 'the cup is filled with water' -> yes"


def test_repeat_until_sees_the_stage_outcome():
    """A geometric predicate reads what the executor reported at the stage's end."""
    levels: list[float] = []

    def filled(ctx: ConditionContext) -> bool:
        level = 0.3 * float(ctx.state["iteration"])  # type: ignore[arg-type]
        levels.append(level)
        return level >= 0.8

    trace = run_program(
        program(("repeat this stage until the cup is filled", None)),
        Recorder(),
        PredicateRegistry({"the cup is filled": filled}),
    )
    assert trace.sequence == ((1, 1), (1, 2), (1, 3))
    assert levels == pytest.approx([0.3, 0.6, 0.9])


def test_teapot_note_is_read_literally():
    """ "go to stage 3 if satisfied; goto stage 4 if not": tilts again while the answer is yes."""
    cond = ScriptedCondition({"the cup is filled with water": [True, True, False]})
    note = "go to stage 3 if satisfied; goto stage 4 if not satisfied"
    trace = run_program(
        program(None, None, ("the cup is filled with water", note), None), Recorder(), cond
    )
    assert trace.stages == (1, 2, 3, 3, 3, 4)


def test_goto_skips_and_jumps_back():
    cond = ScriptedCondition({"c": [False, True]})
    trace = run_program(
        program(
            ("go to stage 3", None),
            None,
            ("c", "go to stage 4 if satisfied; goto stage 2 if not"),
            None,
        ),
        Recorder(),
        cond,
    )
    assert trace.stages == (1, 3, 2, 3, 4)


def test_paper_loop_in_a_loop_gives_the_exact_visit_sequence():
    """Stage 3 and stage 4 each carry a branch (appendix, loop-in-a-loop example)."""
    cond = ScriptedCondition({"c3": [True, False, True, True, False], "c4": [True, False]})
    trace = run_program(
        program(
            None,
            None,
            ("c3", "go to stage 3 if satisfied; goto stage 4 if not satisfied"),
            ("c4", "go to stage 3 if satisfied; goto stage 5 if not satisfied"),
            None,
        ),
        Recorder(),
        cond,
    )
    assert trace.sequence == (
        (1, 1),
        (2, 1),
        (3, 1),
        (3, 2),
        (4, 1),
        (3, 1),  # re-entered from stage 4, outside its self-loop: counts afresh
        (3, 2),
        (3, 3),
        (4, 2),  # stage 4 counts the outer passes
        (5, 1),
    )
    assert trace.completed


def test_inner_repeat_runs_its_full_count_on_every_outer_pass():
    cond = ScriptedCondition({"the pile is done": [False, False, True]})
    trace = run_program(
        program(
            None,
            ("repeat this stage 3 times", None),
            ("the pile is done", "go to stage 4 if satisfied; repeat stage 2 if not"),
            None,
        ),
        Recorder(),
        cond,
    )
    assert trace.executions(2) == 9
    assert trace.sequence == (
        (1, 1),
        *(
            ((2, 1), (2, 2), (2, 3), (3, 1))
            + ((2, 1), (2, 2), (2, 3), (3, 2))
            + ((2, 1), (2, 2), (2, 3), (3, 3))
        ),
        (4, 1),
    )


def test_repeat_counter_resets_when_its_loop_is_left_half_way_and_re_entered():
    """Stage 2 aborts the 2..3 loop once after one pass; re-entered from stage 1 it runs 3 passes."""
    cond = ScriptedCondition(
        {"abort": [False, True, False, False, False], "finished": [False, True]}
    )
    trace = run_program(
        program(
            None,
            ("abort", "go to stage 4 if satisfied"),
            ("repeat stages 2 to 3 for 3 times", None),
            ("finished", "go to stage 1 if not satisfied"),
        ),
        Recorder(),
        cond,
    )
    assert trace.sequence == (
        (1, 1),
        (2, 1),
        (3, 1),
        (2, 2),  # aborts here, one pass of the loop done
        (4, 1),
        (1, 2),
        (2, 1),  # loop 2..3 re-entered from outside: counters reset
        (3, 1),
        (2, 2),
        (3, 2),
        (2, 3),
        (3, 3),
        (4, 2),
    )
    assert trace.completed


def test_runaway_loop_raises_a_clear_flow_error():
    rec = Recorder()
    cond = PredicateRegistry({"c": lambda ctx: False})
    flows = (None, ("c", "go to stage 3 if satisfied; goto stage 2 if not satisfied"), None)
    with pytest.raises(RunawayFlowError) as info:
        run_program(program(*flows), rec, cond, max_transitions=50)
    err = info.value
    assert isinstance(err, FlowError)
    assert err.looped == (2,)
    assert len(err.trace.visits) == 50 and not err.trace.completed
    message = str(err)
    assert "50 transitions" in message and "stage 2 kept looping" in message
    assert "stage 2 ran 49 times" in message and "'c'" in message
    assert len(rec.contexts) == 50


def test_unconditional_goto_cycle_is_reported_as_such():
    with pytest.raises(RunawayFlowError, match=r"stages 1, 2 kept looping.*unconditional goto"):
        run_program(
            program(None, ("go to stage 1", None)), Recorder(), NO_CONDITIONS, max_transitions=20
        )


def test_a_failed_stage_stops_the_machine_and_reports_it():
    rec = Recorder(fail_at_visit=3)
    trace = run_program(
        program(None, ("repeat this stage 5 times", None), None), rec, NO_CONDITIONS
    )
    assert not trace.completed
    assert trace.failed_stage == 2
    assert trace.message == "could not reach the pose of stage 2"
    assert trace.stages == (1, 2, 2, 2)
    assert trace.visits[-1].outcome.failed and trace.visits[-1].next_stage is None
    assert len(rec.contexts) == 4


def test_invalid_targets_fail_before_any_stage_runs():
    rec = Recorder()
    with pytest.raises(FlowError, match="valid stages are 1..2"):
        run_program(program(None, ("go to stage 4", None)), rec, NO_CONDITIONS)
    assert rec.contexts == []


def test_executor_must_return_a_stage_outcome():
    with pytest.raises(FlowError, match="must return a StageOutcome"):
        run_program(program(None), lambda n, s, c: None, NO_CONDITIONS)  # type: ignore[arg-type,return-value]


def test_unknown_condition_propagates_with_the_known_names():
    cond = PredicateRegistry({"the drawer is open": lambda ctx: True})
    with pytest.raises(FlowError, match="known conditions are: 'the drawer is open'"):
        run_program(program(("the cup is filled", None)), Recorder(), cond)


def test_loop_intervals_and_innermost_loops():
    p = program(
        None,
        None,
        ("c3", "go to stage 3 if satisfied; goto stage 4 if not satisfied"),
        ("c4", "go to stage 3 if satisfied; goto stage 5 if not satisfied"),
        None,
    )
    intervals, innermost = loop_intervals(program_flows(p))
    assert intervals == ((3, 3), (3, 4))
    assert innermost[1:6] == (None, None, (3, 3), (3, 4), None)


# A random program whose only flows are "repeat this stage N times" / "repeat stages a to b
# N times" with properly nested bodies: each stage executes the product of the counts of the
# loops around it, and the whole run has the sum of those products.
@st.composite
def nested_repeat_programs(draw):
    n = draw(st.integers(1, 6))
    flows: list[tuple[str, None] | None] = [None] * n
    counts: list[tuple[int, int, int]] = []  # (start, end, count)

    def fill(lo: int, hi: int, depth: int) -> None:
        s = lo
        while s <= hi:
            e = draw(st.integers(s, hi))
            if depth < 3 and draw(st.booleans()):
                count = draw(st.integers(1, 3))
                # inner loops must end before the outer end (one flow per stage)
                if e > s:
                    fill(s, e - 1, depth + 1)
                flows[e - 1] = (
                    (f"repeat this stage {count} times", None)
                    if s == e
                    else (f"repeat stages {s} to {e} for {count} times", None)
                )
                counts.append((s, e, count))
            s = e + 1

    fill(1, n, 0)
    return program(*flows), counts


@settings(max_examples=150, deadline=None)
@given(nested_repeat_programs())
def test_repeat_only_programs_execute_the_product_of_their_counts(case):
    p, counts = case
    trace = run_program(p, Recorder(), NO_CONDITIONS, max_transitions=10_000)
    assert trace.completed
    expected = []
    for s in range(1, len(p.stages) + 1):
        product = 1
        for a, b, count in counts:
            if a <= s <= b:
                product *= count
        expected.append(product)
        assert trace.executions(s) == product
    assert len(trace.visits) == sum(expected)
    # Within every run of its innermost loop a stage counts 1, 2, ...: never above the product.
    assert all(1 <= v.iteration <= expected[v.stage - 1] for v in trace.visits)


class Raising:
    """A condition that must never be asked."""

    def evaluate(self, condition_text: str, context: ConditionContext) -> bool:
        raise FlowError(f"asked {condition_text!r}")


def test_a_finished_outcome_stops_the_machine_without_asking_its_flow():
    """Once the episode is over (task success), the flow's condition is never asked, so an
    undecidable condition cannot turn a success into an error."""

    def execute(number: int, stage: Stage, ctx: StageContext) -> StageOutcome:
        return StageOutcome(message="task success observed", finished=number == 2)

    trace = run_program(
        program(None, ("the ball is in the hoop", "go to stage 1 if not satisfied"), None),
        execute, Raising(),
    )
    assert trace.completed and trace.stages == (1, 2)
    assert "ended after stage 2: task success observed" in trace.message


def test_end_flow_ends_the_program_after_its_stage():
    trace = run_program(program(None, ("end the task", None), None), Recorder(), NO_CONDITIONS)
    assert trace.completed and trace.stages == (1, 2)
    assert trace.visits[-1].reason == "end the task"


def test_bounded_repeat_until_runs_at_most_its_limit_then_goes_on():
    """ "repeat until c (max 3 times)" runs the body 3 times when c never holds, and fewer when
    c holds earlier; the bound resets when the loop is entered again."""
    never = PredicateRegistry({"c": lambda ctx: False})
    trace = run_program(
        program(None, ("repeat this stage until c (max 3 times)", None), None), Recorder(), never
    )
    assert trace.completed and trace.stages == (1, 2, 2, 2, 3)
    assert "limit 3 reached" in trace.visits[3].reason
    second = ScriptedCondition({"c": [False, True]})
    trace = run_program(
        program(None, ("repeat this stage until c (max 3 times)", None), None), Recorder(), second
    )
    assert trace.stages == (1, 2, 2, 3)
    outer = PredicateRegistry({"c": lambda ctx: False})
    trace = run_program(
        program(None, ("repeat this stage until c (max 2 times)", None), ("repeat stages 1 to 3 for 2 times", None)),
        Recorder(), outer,
    )
    assert trace.stages == (1, 2, 2, 3, 1, 2, 2, 3)


def test_a_flow_to_the_stage_after_the_last_ends_the_program_and_says_so():
    """ "go to stage 3 if satisfied" on the last of 2 stages ends the program when the
    condition holds (no error); the visit's reason records that stage 3 is the end."""
    rec = Recorder()
    prog = program(None, ("the ball is in the hoop", "go to stage 3 if satisfied; go to stage 2 "
                          "if not satisfied"))
    trace = run_program(prog, rec, ScriptedCondition({"the ball is in the hoop": [False, True]}))
    assert trace.completed and trace.sequence == ((1, 1), (2, 1), (2, 2))
    assert trace.visits[-1].next_stage is None
    assert "stage 3 is past the last stage: the program ends" in trace.visits[-1].reason
