"""Run a TaskProgram stage by stage, following its flow constraints.

Pure logic: the executor (solve, plan, move) is passed in as
``execute_stage(stage_number, stage, context) -> StageOutcome`` and the flow conditions are
decided by a :class:`~geomanip.execution.conditions.Condition`.

Semantics (all stage numbers 1-based):

* A stage without a flow constraint is followed by the next; after the last stage the program
  ends and the trace is ``completed``.
* ``RepeatN(count, start)`` on stage ``b``: the body ``start..b`` executes ``count`` times in
  total ("repeat this stage 12 times" = 12 executions = the paper's 12 × 30° orbit). Its
  counter counts finished passes through the body; it is reset to 0 when the loop exits and
  whenever control enters the body from a stage outside it (so an inner repeat inside an outer
  loop runs its full count on every outer pass, and a loop left half-way by a branch starts
  over when entered again).
* ``Branch`` / ``RepeatUntil``: the condition is asked once, after the stage executes, with
  the stage's outcome (observation, state) in the context.
* ``Goto(k)``: go to stage k. ``End``: the program ends after this stage (completed).
* ``RepeatUntil`` with a ``limit``: the body runs at most ``limit`` times (counted like a
  ``RepeatN``'s passes), then control goes to its exit whatever the condition says.
* An outcome with ``finished`` (the episode is over: the task succeeded, or the step budget is
  spent) stops the machine after that stage without asking its flow: the trace is
  ``completed`` when the outcome did not fail, and its message says why it stopped. So no flow
  condition is ever asked once the task has succeeded.
* The *iteration* of a visit counts the executions of that stage within the current run of its
  innermost loop (:func:`loop_intervals`): it starts at 1 and resets whenever control enters that
  loop from a stage outside it. In the paper's loop-in-a-loop (stage 3: "go to stage 3 if
  satisfied; goto stage 4 if not"; stage 4: "go to stage 3 if satisfied; goto stage 5 if not"),
  stage 3 counts its self-loop passes afresh after each jump back from stage 4, while stage 4
  counts the outer passes. A stage in no loop always has iteration 1. For "repeat this stage N
  times" the iterations are 1..N.
* A failed outcome stops the machine: the trace is not completed and names the stage.
  Exceptions from the executor or the condition propagate unchanged.
* At most ``max_transitions`` stage executions: one more raises :class:`RunawayFlowError`
  (a :class:`~geomanip.errors.FlowError`) naming the stages that looped.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from geomanip.envs.base import Observation
from geomanip.errors import FlowError
from geomanip.execution.conditions import Condition, ConditionContext
from geomanip.execution.flow import (
    Branch,
    End,
    Flow,
    Goto,
    Next,
    RepeatN,
    RepeatUntil,
    flow_targets,
    program_flows,
)
from geomanip.program.ir import Stage, TaskProgram

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StageContext:
    """What the executor is told about the stage it is asked to run.

    Attributes:
        stage: 1-based stage number.
        iteration: executions of this stage in the current run of its innermost loop,
            counting this one (1 the first time; see the module docstring).
        visit: 0-based index of this execution in the whole run.
        came_from: the stage executed just before (None at the start).
    """

    stage: int
    iteration: int
    visit: int
    came_from: int | None


@dataclass(frozen=True)
class StageOutcome:
    """What the executor reports after running one stage.

    Attributes:
        failed: True when the executor could not do the stage; the machine stops.
        message: why it failed (or any remark).
        steps: environment steps the stage used.
        solve: a plain summary of the stage's solve (costs, iterations), for the run record.
        observation: the observation at the stage's end, for conditions that look at images.
        state: any other values a condition may need (e.g. part clouds), for the condition.
        finished: the episode is over (task success, or no steps left): the machine stops
            after this stage without reading its flow.
    """

    failed: bool = False
    message: str = ""
    steps: int = 0
    solve: Mapping[str, object] = field(default_factory=dict)
    observation: Observation | None = None
    state: Mapping[str, object] = field(default_factory=dict)
    finished: bool = False

    @classmethod
    def done(
        cls,
        *,
        steps: int = 0,
        solve: Mapping[str, object] | None = None,
        observation: Observation | None = None,
        state: Mapping[str, object] | None = None,
        message: str = "",
    ) -> StageOutcome:
        """A successful outcome."""
        return cls(False, message, steps, dict(solve or {}), observation, dict(state or {}))

    @classmethod
    def fail(
        cls,
        message: str,
        *,
        steps: int = 0,
        solve: Mapping[str, object] | None = None,
        observation: Observation | None = None,
        state: Mapping[str, object] | None = None,
    ) -> StageOutcome:
        """A failed outcome saying why in ``message``."""
        return cls(True, message, steps, dict(solve or {}), observation, dict(state or {}))


@dataclass(frozen=True)
class Visit:
    """One execution of one stage.

    Attributes:
        stage: 1-based stage number.
        iteration: as in :class:`StageContext`.
        outcome: what the executor reported.
        wall_s: wall-clock seconds the executor took.
        next_stage: where control went next (None when the program ended or the stage failed).
        reason: the transition in words, e.g. "repeat 3/12", "'the cup is filled' → no".
    """

    stage: int
    iteration: int
    outcome: StageOutcome
    wall_s: float
    next_stage: int | None
    reason: str


@dataclass(frozen=True)
class MachineTrace:
    """Every stage execution of a run, in order.

    Attributes:
        visits: the executions, in order.
        completed: True when control ran past the last stage; False when a stage failed.
        failed_stage: the stage that failed, if any.
        message: the failure message ("" when completed).
    """

    visits: tuple[Visit, ...]
    completed: bool
    failed_stage: int | None = None
    message: str = ""

    @property
    def stages(self) -> tuple[int, ...]:
        """The visited stage numbers, in order."""
        return tuple(v.stage for v in self.visits)

    @property
    def sequence(self) -> tuple[tuple[int, int], ...]:
        """(stage, iteration) of every visit, in order."""
        return tuple((v.stage, v.iteration) for v in self.visits)

    @property
    def steps(self) -> int:
        """Environment steps over all visits."""
        return sum(v.outcome.steps for v in self.visits)

    def executions(self, stage: int) -> int:
        """How many times ``stage`` executed."""
        return sum(1 for v in self.visits if v.stage == stage)


class RunawayFlowError(FlowError):
    """The stage machine exceeded its transition bound.

    Attributes:
        trace: the visits made before the machine stopped (not completed).
        looped: the stages seen in the last part of the run, sorted.
    """

    def __init__(self, message: str, trace: MachineTrace, looped: tuple[int, ...]) -> None:
        super().__init__(message)
        self.trace = trace
        self.looped = looped


def _runaway(
    visits: list[Visit], flows: tuple[Flow, ...], max_transitions: int
) -> RunawayFlowError:
    window = visits[-max(10, len(visits) // 4) :]
    looped = tuple(sorted({v.stage for v in window}))
    counts = Counter(v.stage for v in visits)
    per_stage = ", ".join(f"stage {s} ran {counts[s]} times" for s in looped)
    conditional = [
        f"stage {s}: '{f.condition}'"
        for s in looped
        if isinstance(f := flows[s - 1], Branch | RepeatUntil)
    ]
    hint = (
        "; check the conditions that should end the loop (" + "; ".join(conditional) + ")"
        if conditional
        else "; the loop has no condition that could end it (an unconditional goto cycle)"
    )
    message = (
        f"the program did not finish within {max_transitions} transitions: "
        f"{'stage' if len(looped) == 1 else 'stages'} {', '.join(map(str, looped))} kept looping "
        f"({per_stage}){hint}; raise max_transitions "
        "only if the loop is meant to be this long"
    )
    trace = MachineTrace(visits=tuple(visits), completed=False, message=message)
    return RunawayFlowError(message, trace, looped)


def loop_intervals(
    flows: tuple[Flow, ...],
) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int] | None, ...]]:
    """The loops of a program and the innermost loop of every stage.

    A loop is an interval ``(a, b)`` of stages with a backward (or self) transition ``b → a``
    in stage ``b``'s flow, whether or not it is ever taken. The innermost loop of stage ``s``
    is the shortest interval containing it (ties: the later start); ``None`` when ``s`` is in
    no loop. Returns (sorted intervals, innermost per stage indexed by stage number, index 0
    unused).
    """
    found: set[tuple[int, int]] = set()
    for b, flow in enumerate(flows, 1):
        found.update((t, b) for t in flow_targets(flow, b) if t <= b)
    intervals = tuple(sorted(found))
    innermost: list[tuple[int, int] | None] = [None] * (len(flows) + 2)
    for s in range(1, len(flows) + 1):
        containing = [(b - a, -a, (a, b)) for a, b in intervals if a <= s <= b]
        innermost[s] = min(containing)[2] if containing else None
    return intervals, tuple(innermost)


def run_program(
    program: TaskProgram,
    execute_stage: Callable[[int, Stage, StageContext], StageOutcome],
    condition: Condition,
    *,
    max_transitions: int = 200,
) -> MachineTrace:
    """Execute ``program`` with ``execute_stage``, following its flow constraints.

    Args:
        program: the stages and their flow constraints (parsed by
            :func:`geomanip.execution.flow.program_flows` before anything runs, so a bad flow
            fails before the first stage executes).
        execute_stage: runs one stage; returns its outcome.
        condition: decides Branch and RepeatUntil conditions.
        max_transitions: the most stage executions allowed.

    Returns:
        The trace; ``completed`` is False when a stage failed.

    Raises:
        FlowError: a flow constraint cannot be read or names a missing stage.
        RunawayFlowError: more than ``max_transitions`` executions.
    """
    if max_transitions < 1:
        raise FlowError(f"max_transitions must be ≥ 1, got {max_transitions}")
    flows = program_flows(program)
    n = len(program.stages)
    loops = {
        b: f.start
        for b, f in enumerate(flows, 1)
        if isinstance(f, RepeatN) or (isinstance(f, RepeatUntil) and f.limit is not None)
    }
    intervals, innermost = loop_intervals(flows)
    members: dict[tuple[int, int], list[int]] = {iv: [] for iv in intervals}
    for s, iv in enumerate(innermost):
        if iv is not None:
            members[iv].append(s)
    repeat_done: dict[int, int] = dict.fromkeys(loops, 0)
    iteration = [0] * (n + 2)
    visits: list[Visit] = []
    current, came_from = 1, 0  # 0 = the program's start

    while current <= n:
        if len(visits) >= max_transitions:
            raise _runaway(visits, flows, max_transitions)
        if innermost[current] is None:
            iteration[current] = 0
        for a, b in intervals:
            if a <= current <= b and not a <= came_from <= b:  # loop a..b entered from outside
                for s in members[(a, b)]:
                    iteration[s] = 0
                if loops.get(b) == a:
                    repeat_done[b] = 0
        iteration[current] += 1
        stage = program.stages[current - 1]
        ctx = StageContext(
            stage=current,
            iteration=iteration[current],
            visit=len(visits),
            came_from=came_from or None,
        )
        t0 = time.perf_counter()
        outcome = execute_stage(current, stage, ctx)
        wall_s = time.perf_counter() - t0
        if not isinstance(outcome, StageOutcome):
            raise FlowError(
                f"stage {current}: execute_stage returned {type(outcome).__name__}; it must "
                "return a StageOutcome"
            )
        if outcome.failed:
            visits.append(Visit(current, ctx.iteration, outcome, wall_s, None, "failed"))
            logger.info("stage %d failed: %s", current, outcome.message)
            return MachineTrace(
                visits=tuple(visits),
                completed=False,
                failed_stage=current,
                message=outcome.message or f"stage {current} failed",
            )

        if outcome.finished:
            visits.append(Visit(current, ctx.iteration, outcome, wall_s, None, "episode over"))
            logger.info("stage %d: the episode is over (%s)", current, outcome.message)
            return MachineTrace(
                visits=tuple(visits),
                completed=True,
                message=f"the episode ended after stage {current}: "
                + (outcome.message or "episode over"),
            )

        flow = flows[current - 1]
        target, reason = _transition(
            flow, current, ctx.iteration, outcome, condition, repeat_done, n
        )
        if target == n + 1 and not isinstance(flow, Next | End):
            reason += f"; stage {n + 1} is past the last stage: the program ends"
        visits.append(
            Visit(current, ctx.iteration, outcome, wall_s, target if target <= n else None, reason)
        )
        logger.debug("stage %d (iteration %d): %s -> %d", current, ctx.iteration, reason, target)
        came_from, current = current, target

    return MachineTrace(visits=tuple(visits), completed=True)


def _transition(
    flow: Flow,
    stage: int,
    iteration: int,
    outcome: StageOutcome,
    condition: Condition,
    repeat_done: dict[int, int],
    stage_count: int,
) -> tuple[int, str]:
    """The stage to go to after ``stage`` executed, and why."""
    if isinstance(flow, Next):
        return stage + 1, "next"
    if isinstance(flow, Goto):
        return flow.target, f"go to stage {flow.target}"
    if isinstance(flow, End):
        return stage_count + 1, "end the task"
    if isinstance(flow, RepeatN):
        repeat_done[stage] += 1
        done = repeat_done[stage]
        if done < flow.count:
            return flow.start, f"repeat {done}/{flow.count}"
        repeat_done[stage] = 0
        return stage + 1, f"repeat {done}/{flow.count} done"
    cctx = ConditionContext(
        stage=stage, iteration=iteration, observation=outcome.observation, state=outcome.state
    )
    holds = bool(condition.evaluate(flow.condition, cctx))
    answer = "yes" if holds else "no"
    if isinstance(flow, Branch):
        return (flow.if_true if holds else flow.if_false), f"'{flow.condition}' -> {answer}"
    if flow.limit is not None:
        repeat_done[stage] += 1
        done = repeat_done[stage]
        if holds or done >= flow.limit:
            repeat_done[stage] = 0
            bound = "" if holds else f" (limit {flow.limit} reached)"
            return flow.exit, f"until '{flow.condition}' -> {answer}{bound}"
        return flow.start, f"until '{flow.condition}' -> {answer} ({done}/{flow.limit})"
    return (flow.exit if holds else flow.start), f"until '{flow.condition}' -> {answer}"
