"""Interpret a stage's flow constraint into a typed transition rule.

The paper writes a flow constraint as ``<"flow constraints", "condition"> (note)``. The IR keeps
the two texts (:class:`geomanip.program.ir.FlowConstraint`: ``condition`` and ``note``); this
module reads them into one of six typed flows, with every stage number resolved to an absolute,
1-based stage:

========================  ==================================================================
flow                      meaning after the stage has executed
========================  ==================================================================
:class:`Next`             no flow constraint: go on to the next stage.
:class:`Goto`             go to stage ``target`` unconditionally.
:class:`End`              the task is over: the program ends after this stage.
:class:`RepeatN`          the body ``start .. this stage`` executes ``count`` times **in
                          total**, then go on. "repeat this stage 12 times" = 12 executions
                          (the paper's orbit: 12 × 30° = 360°), not 1 + 12
                          (the paper's chapter-3 counter code, ``if CNT < N: CNT += 1;
                          return i``, would run N + 1 times; we follow the orbit's sum).
:class:`Branch`           ask ``condition``; go to ``if_true`` when it holds, ``if_false``
                          when not. A branch the text leaves out means the next stage.
:class:`RepeatUntil`      ask ``condition``; when it holds go to ``exit`` (normally the next
                          stage), otherwise go back to ``start`` (normally this stage). With
                          ``limit``, the body runs at most ``limit`` times in total and then
                          goes to ``exit`` whatever the answer ("repeat until … (max 3 times)").
========================  ==================================================================

A target ``stage_count + 1`` means "the program ends" (:func:`is_end`); "end the task" as a
branch action is that target.

Accepted phrasings (case, articles, "goto"/"go to", a trailing full stop and a trailing
parenthetical remark in a repeat form are all ignored; a number is digits or a word up to
twenty; "stage" may be "step"):

1. **Repeat N times**: ``repeat this stage 12 times``, ``repeat this stage for 12 times (360
   degrees in total)``, ``repeat stage 2 for 3 times``, ``repeat stages 2 to 3 for 3 times``,
   ``repeat this stage twice``.
2. **Repeat until**: ``repeat this stage until the box reaches the table edge``, ``repeat stage
   2 until …``, ``… until the cup is filled, then go to stage 5``, ``until the cup is filled``,
   ``wait until …``; ``repeat 'tilt teapot' until the cup is filled`` (a stage named in quotes;
   the paper's task decomposition example), given the stage names.
3. **Bounded repeat**: any repeat-until (or retry) with ``(max 3 times)``, ``(at most 3
   times)``, ``up to 3 times``, ``(maximum 3 attempts)``, ``no more than 3 tries``: the body
   runs at most that many times in total, then the flow goes on.
4. **Go to**: ``go to stage 4``, ``goto the next stage``, ``proceed to stage 3``, ``move on to
   the next stage``, ``continue to stage 4``, ``return to stage 1``, ``back to stage 2``,
   ``jump to stage 2``, ``advance to stage 3``, ``next stage``, ``continue``, ``proceed``; with a
   trailing remark that is an action in the gerund, ``go to stage 2 after closing the
   gripper`` (the remark is dropped: the closing is the stage's own work).
5. **End**: ``end task``, ``end the task``, ``finish``, ``stop``, ``done``, ``task complete``,
   ``the task is complete``, ``terminate``, ``end``.
6. **Retry**: ``retry stage 1``, ``retry this stage``, ``retry``, ``try again``, ``try again
   from stage 2``: repeat from that stage until *the stage succeeded* (the carrying stage's own
   sub-goal constraints hold, a grasp is verified; see
   :mod:`geomanip.execution.predicates`), then go on — a retry on its own is a retry on failure.
7. **Conditions with an if-clause**, in the condition text: ``if the ball is grasped, go to stage
   3; otherwise go to stage 1``, ``if the ball is grasped then go to stage 3 else retry stage
   1``, ``go to stage 3 if the ball is grasped, else repeat stage 1``, ``if the ball is not
   grasped, retry stage 1`` (the branch left out is the next stage); ``go to stage 3 when the
   ball is grasped`` is the same as ``if``. ``go to stage 3 once / after / as soon as the ball
   is grasped`` waits for the condition: a forward target is :class:`RepeatUntil` on this stage,
   a backward one a :class:`Branch` whose other branch is the next stage.
8. **A condition with a branch note**: ``go to stage 3 if satisfied; goto stage 4 if not
   satisfied``, ``go to stage 3 if satisfied; repeat stage 2 if not``, ``goto stage 5 if not
   satisfied``, ``if satisfied go to stage 3, otherwise go to stage 2``. The clauses are separated
   by ``;`` or ``,``; a clause is an action (``go to stage k``, ``go to the next stage``,
   ``repeat this stage``, ``repeat stage k``, ``retry stage k``, ``end the task``) and a polarity
   (``if satisfied`` / ``if true`` / ``if yes`` or ``if not satisfied`` / ``if not`` / ``if
   false`` / ``if no``, or ``otherwise`` / ``else`` for the branch not yet given), in either
   order. The note may also sit in parentheses at the end of the condition text itself.
9. **A condition with a transition note**: the note ``go to stage k`` / ``Stage 1 to Stage 2``
   / ``stage 1 -> stage 2`` / ``end the task`` (the form flows gathered in a trailing section
   take) names where the condition leads: a forward target (or the end) waits for the
   condition, :class:`RepeatUntil` ``(condition, this stage, k)``; a backward target is
   ``Branch(condition, k, next stage)``. A ``Stage i to Stage k`` prefix of the condition text
   itself is read the same way.
10. **A bare condition** (no note): the paper's "repeat until the cup is filled" reading
    (appendix, chapter 3): :class:`RepeatUntil` on this stage, exit to the next. A leading
    ``if`` / ``check whether`` is dropped.

A note next to a condition that is itself a complete flow (forms 1–7) is a remark and is not
read. Everything else is a :class:`~geomanip.errors.FlowError` that lists
:data:`ACCEPTED_FORMS`.

The notes are read **literally**. The paper's teapot example (stage 3, "the cup is filled with
water", "go to stage 3 if satisfied; goto stage 4 if not satisfied") thus tilts again when the
cup *is* filled and goes on to placing the teapot when it is not — the reverse of what the task
means; the paper's own code for the same condition (chapter 3) returns ``i+1`` on "yes" and
``i`` on "no". We do not second-guess a note: a program that wants "repeat until filled" writes
the condition without a note, or "go to stage 4 if satisfied; repeat this stage if not".

Targets are validated against the program's stage count: an explicit stage number must lie in
``1 .. stage_count + 1``. "The next stage" of the last stage resolves to ``stage_count + 1``,
which means "the program ends" (:func:`is_end`); an explicit ``stage N+1`` in an N-stage program
("go to stage 4 if satisfied" on the last of 3 stages — a model numbering past its last stage)
means the same and is accepted as the end: logged at parse time, ``End.written`` keeps the number
of an unconditional one, and the stage machine's transition reason says the program ends there.
A number beyond ``N + 1`` (or below 1) is a :class:`~geomanip.errors.FlowError` that lists the
valid stages.

Which condition texts can be *decided* is not this module's business: see
:mod:`geomanip.execution.predicates` and :func:`flow_conditions`.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field

from geomanip.errors import FlowError
from geomanip.program.ir import FlowConstraint, TaskProgram

log = logging.getLogger(__name__)

STAGE_SUCCEEDED = "the stage succeeded"
"""The condition a bare "retry" waits for (decided by :mod:`geomanip.execution.predicates`)."""

ACCEPTED_FORMS: tuple[str, ...] = (
    '"repeat this stage N times" / "repeat this stage for N times (remark)"',
    '"repeat stage K for N times" / "repeat stages K to THIS for N times"',
    '"repeat this stage until CONDITION" / "repeat stage K until CONDITION, then go to stage J"'
    ' / "until CONDITION"',
    '"repeat until CONDITION (max N times)" / "... up to N times" (a bounded repeat)',
    '"go to stage K" / "go to the next stage" / "proceed to stage K" / "move on to the next '
    'stage" / "continue to stage K" / "return to stage K" / "back to stage K" / '
    '"go to stage K after closing the gripper"',
    '"end task" / "end the task" / "finish" / "stop" / "done" / "task complete"',
    '"retry stage K" / "retry this stage" / "try again from stage K" (until the stage succeeded)',
    '"if CONDITION, go to stage K; otherwise go to stage J" / "go to stage K if CONDITION, else '
    'repeat stage J" / "go to stage K once CONDITION"',
    '"CONDITION" with note "go to stage K if satisfied; go to stage J if not satisfied" '
    '(either branch may be left out: it then means the next stage; "repeat this stage", '
    '"repeat stage K", "retry stage K", "end the task" and "otherwise ..." are accepted as '
    'clauses)',
    '"CONDITION" with note "go to stage K" / "Stage I to Stage K" (forward: wait for CONDITION '
    'here, then go to K; backward: go back to K if CONDITION)',
    '"CONDITION" without a note: repeat this stage until CONDITION holds',
)
"""Human-readable list of the flow phrasings :func:`parse_flow` accepts (used in errors)."""


@dataclass(frozen=True)
class Next:
    """No flow constraint: the next stage follows."""

    def describe(self) -> str:
        return "next stage"


@dataclass(frozen=True)
class Goto:
    """Go to stage ``target`` (1-based) unconditionally."""

    target: int

    def describe(self) -> str:
        return f"go to stage {self.target}"


@dataclass(frozen=True)
class End:
    """The task is over: the program ends after the stage carrying this flow.

    Attributes:
        written: the stage number the text wrote when it said "go to stage N+1" of an N-stage
            program (the end, numbered past the last stage); None for "end the task". Not
            compared: both are the same flow.
    """

    written: int | None = field(default=None, compare=False)

    def describe(self) -> str:
        if self.written is not None:
            return f"end the task (written 'stage {self.written}', one past the last stage)"
        return "end the task"


@dataclass(frozen=True)
class RepeatN:
    """Execute the body ``start .. (the stage carrying this flow)`` ``count`` times in total.

    Attributes:
        count: total executions of the body (≥ 1); 12 for the paper's 12 × 30° orbit.
        start: 1-based first stage of the body; the carrying stage itself for "repeat this
            stage".
    """

    count: int
    start: int

    def describe(self) -> str:
        return f"repeat from stage {self.start}, {self.count} times in total"


@dataclass(frozen=True)
class Branch:
    """Ask ``condition`` after the stage; go to ``if_true`` when it holds, else ``if_false``."""

    condition: str
    if_true: int
    if_false: int

    def describe(self) -> str:
        return f"if '{self.condition}' go to stage {self.if_true}, otherwise stage {self.if_false}"


@dataclass(frozen=True)
class RepeatUntil:
    """Go back to ``start`` until ``condition`` holds, then go to ``exit``.

    Equivalent to ``Branch(condition, if_true=exit, if_false=start)`` when ``limit`` is None;
    kept distinct because it is the paper's "repeat … until" reading of a bare condition.

    Attributes:
        condition: the condition text.
        start: 1-based first stage of the body.
        exit: where control goes once the condition holds.
        limit: at most this many executions of the body in total, then ``exit`` whatever the
            answer (None: unbounded, up to the stage machine's transition bound).
    """

    condition: str
    start: int
    exit: int
    limit: int | None = None

    def describe(self) -> str:
        bound = f" (at most {self.limit} times)" if self.limit is not None else ""
        return (
            f"repeat from stage {self.start} until '{self.condition}'{bound}, "
            f"then stage {self.exit}"
        )


Flow = Next | Goto | End | RepeatN | Branch | RepeatUntil
"""A typed flow rule; every stage number in it is absolute and 1-based."""


def is_end(target: int, stage_count: int) -> bool:
    """True when ``target`` means "the program ends" (one past the last stage)."""
    return target == stage_count + 1


def flow_targets(flow: Flow, stage: int) -> tuple[int, ...]:
    """Every stage ``flow`` (carried by ``stage``) can transfer to, in a fixed order (an
    :class:`End` transfers to no stage)."""
    if isinstance(flow, Next):
        return (stage + 1,)
    if isinstance(flow, Goto):
        return (flow.target,)
    if isinstance(flow, End):
        return ()
    if isinstance(flow, RepeatN):
        return (flow.start, stage + 1)
    if isinstance(flow, Branch):
        return (flow.if_true, flow.if_false)
    return (flow.start, flow.exit)


def flow_condition(flow: Flow) -> str | None:
    """The condition ``flow`` asks about, if any."""
    return flow.condition if isinstance(flow, Branch | RepeatUntil) else None


def flow_conditions(program: TaskProgram) -> tuple[tuple[int, str], ...]:
    """``(stage, condition text)`` of every flow of ``program`` that asks a condition, in stage
    order (reads the flows: raises FlowError for an unreadable one)."""
    return tuple(
        (i, cond)
        for i, flow in enumerate(program_flows(program), 1)
        if (cond := flow_condition(flow)) is not None
    )


# --------------------------------------------------------------------------------------------
# Text normalisation and small grammars.

_NUMBER_WORDS: dict[str, int] = {
    word: value
    for value, word in enumerate(
        re.split(
            r"\s+",
            "zero one two three four five six seven eight nine ten eleven twelve thirteen "
            "fourteen fifteen sixteen seventeen eighteen nineteen twenty",
        )
    )
}
_NUM = r"(\d+|" + "|".join(_NUMBER_WORDS) + r")"
_STAGE_WORD = r"(?:stage|step)"
_THIS = rf"(?:(?:this|the current|the same|current|the) {_STAGE_WORD})"
_NEXT = rf"(?:(?:the )?(?:next|following|subsequent) {_STAGE_WORD})"
_GO = (
    r"(?:(?:then |and )?(?:go ?to|goto|go back to|go on to|jump(?: back)? to|return to|back to"
    r"|proceed to|move on to|move to|continue (?:to|with)|continue on to|advance to|head to"
    r"|switch to|transit(?:ion)? to|enter|start))"
)

_RE_REPEAT_N = re.compile(
    rf"^(?:repeat|redo|do)(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<one>\d+)"
    rf"| {_STAGE_WORD}s (?P<a>\d+) (?:to|through|-|and) (?P<b>\d+))?"
    rf"(?: (?:for )?(?P<n>{_NUM}) times?| (?P<word>once|twice|thrice))$"
)
_RE_REPEAT_UNTIL = re.compile(
    rf"^(?:(?:repeat|keep repeating|redo)(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<one>\d+))?"
    rf" |wait |(?:keep going |continue )?)until (?P<cond>.+?)"
    rf"(?:,? (?:and )?then (?:{_GO} )?(?:(?P<exitnext>{_NEXT})|{_STAGE_WORD} (?P<exit>\d+)))?$"
)
_RE_REPEAT_NAMED_UNTIL = re.compile(
    r"^repeat (?:the )?(?:stage )?['\"‘“](?P<name>[^'\"’”]+)['\"’”](?: stage)? until (?P<cond>.+)$"
)
_RE_GOTO = re.compile(rf"^{_GO} (?:(?P<next>{_NEXT})|{_STAGE_WORD} (?P<k>\d+))$")
_RE_GOTO_BARE = re.compile(
    rf"^(?:(?P<next>{_NEXT})|{_STAGE_WORD} (?P<k>\d+)|continue|proceed|go on|move on|next"
    rf"|continue to the next one|proceed to the next one)$"
)
_RE_END = re.compile(
    r"^(?:(?:then )?(?:end|finish|stop|terminate|complete|conclude)"
    r"(?: (?:the |this )?(?:task|program|episode|execution))?"
    r"|done|(?:the )?task (?:is )?(?:complete|completed|done|finished|over|ends)"
    r"|end of (?:the )?(?:task|program)|(?:the )?(?:task|program) ends|exit)$"
)
_RE_RETRY = re.compile(
    rf"^(?:retry|try again|re-?attempt|redo|attempt again)"
    rf"(?: (?:from |with )?(?:{_THIS}|{_STAGE_WORD} (?P<k>\d+)))?$"
)
_RE_LIMIT = re.compile(
    rf"[,;]?\s*\(?\s*(?:for )?(?:max(?:imum)?\.?|at most|up to|no more than|a maximum of)"
    rf"(?: of)? (?P<n>{_NUM}) (?:times?|attempts?|tries|try|iterations?|repetitions?|repeats?"
    r"|retries)(?: in total)?\s*\)?$"
)
_RE_TRANSITION = re.compile(
    rf"^(?:from )?{_STAGE_WORD} (?P<src>\d+) (?:to|->|→|=>|-) {_STAGE_WORD} (?P<dst>\d+)"
    r"(?: flow(?: constraints?)?)?(?:\s*[:,\-–]\s*|\s+|$)(?P<rest>.*)$"
)
_RE_WAIT_KW = re.compile(r"^(?P<action>.+?),? (?P<kw>once|after|as soon as|upon) (?P<rest>.+)$")
_RE_COND_PREFIX = re.compile(
    r"^(?:if|when|whether|check (?:if|whether|that)|verify (?:that|whether|if)|ensure that"
    r"|condition:)\s+"
)

_POS = r"(?:satisfied|met|true|yes|holds|fulfilled|done|successful|succeeded|so)"
_NEG = (
    r"(?:not satisfied|unsatisfied|not met|not true|false|no|not|not fulfilled|not done"
    r"|it does not hold|does not hold|unsuccessful|failed|not successful|not so)"
)
_SUBJ = r"(?:(?:it|the condition|this|that|the constraint)(?: is| has| was)? |is )?"
_RE_WHEN_AFTER = re.compile(
    rf"^(?P<action>.+?),? (?:(?:if|when) {_SUBJ}(?:(?P<neg>{_NEG})|(?P<pos>{_POS}))|(?P<other>otherwise|else))$"
)
_RE_WHEN_BEFORE = re.compile(
    rf"^(?:(?:if|when) {_SUBJ}(?:(?P<neg>{_NEG})|(?P<pos>{_POS}))|(?P<other>otherwise|else)),?(?: then)? (?P<action>.+)$"
)
_RE_ACTION_REPEAT = re.compile(
    rf"^(?:repeat|redo|stay(?: in| at)?|loop back to|go back to|remain (?:in|at))"
    rf"(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<k>\d+))?$"
)
_RE_ACTION_ON = re.compile(
    rf"^(?:continue|proceed|move on|go on|go ahead)(?: (?:to|with) {_NEXT})?$"
)
_RE_POLARITY_ONLY = re.compile(
    rf"^(?:(?:if|when) {_SUBJ}(?:{_NEG}|{_POS})|otherwise|else)(?: then)?$"
)
_RE_CLAUSE_SPLIT = re.compile(
    r"\s*[;,]\s*|\s+(?=(?:otherwise|else)\b)"
    r"|\s+(?:and|or)\s+(?=(?:go|goto|repeat|retry|jump|return|proceed|continue|stay|move|end"
    r"|if|when|otherwise|else)\b)"
)
_RE_TRAILING_PAREN = re.compile(r"^(?P<head>.*?)\s*\((?P<inner>[^()]*)\)$")
_RE_ELSE_SPLIT = re.compile(
    r"\s*[;.]\s*(?:and\s+)?|\s*,?\s+(?=(?:otherwise|else|or else|if not|if it is not|if this is not)\b[ ,])"
)
_RE_ELSE_HEAD = re.compile(
    r"^(?:otherwise|else|or else|if not|if it is not|if this is not|if it does not|if that fails)"
    r"(?: so| satisfied| true| the case)?,?(?: then)? (?P<action>.+)$"
)
_RE_ACTION_WORD = re.compile(
    r"\b(?:then |and )?(?:go|goto|repeat|retry|try|redo|proceed|continue|move|return|back|jump"
    r"|advance|end|finish|stop|stay|remain|loop|head|switch|terminate|done|task|next|stage|step)\b"
)
_RE_GERUND = re.compile(r"^(?:the gripper |it |you )?\w+ing\b")


def _norm(text: str) -> str:
    """Lower case, single spaces, no surrounding quotes, parentheses or final full stop."""
    t = " ".join(text.strip().lower().split())
    t = t.strip("\"'`“”‘’ ")
    while t.startswith("(") and t.endswith(")") and t.count("(") == 1:
        t = t[1:-1].strip()
    return t.rstrip(".!").strip()


def _number(text: str) -> int:
    return int(text) if text.isdigit() else _NUMBER_WORDS[text]


class _Unreadable(Exception):
    """Internal: a piece of flow text matched none of the grammars."""


@dataclass
class _Ctx:
    """What the readers need: the carrying stage, the program size, the stage numbers written."""

    stage: int
    count: int
    explicit: list[int]

    def take(self, k: str) -> int:
        self.explicit.append(int(k))
        return self.explicit[-1]

    @property
    def end(self) -> int:
        return self.count + 1


def _action_target(action: str, c: _Ctx) -> int:
    """The absolute target of one branch action ("go to stage 3", "repeat this stage")."""
    action = action.strip(" ,.")
    m = _RE_GOTO.match(action)
    if m:
        return c.stage + 1 if m.group("next") else c.take(m.group("k"))
    m = _RE_ACTION_REPEAT.match(action)
    if m:
        return c.take(m.group("k")) if m.group("k") else c.stage
    m = _RE_RETRY.match(action)
    if m:
        return c.take(m.group("k")) if m.group("k") else c.stage
    if _RE_ACTION_ON.match(action):
        return c.stage + 1
    m = _RE_GOTO_BARE.match(action)
    if m and action not in ("continue", "proceed", "go on", "move on", "next"):
        return c.stage + 1 if m.group("next") else c.take(m.group("k"))
    if _RE_END.match(action):
        return c.end
    m_go = re.match(r"^(?P<go>.+?) (?:after|before|by|while) \w+ing\b.*$", action)
    if m_go and m_go.group("go") != action:
        return _action_target(m_go.group("go"), c)
    raise _Unreadable(action)


def _is_action(text: str, c: _Ctx) -> int | None:
    """The target of ``text`` when it is one action, else None (nothing recorded)."""
    trial = _Ctx(c.stage, c.count, [])
    try:
        target = _action_target(text, trial)
    except _Unreadable:
        return None
    c.explicit.extend(trial.explicit)
    return target


def _branch_note(note: str, c: _Ctx) -> tuple[int | None, int | None]:
    """Targets (if satisfied, if not satisfied) a branch note names; None where left out."""
    pieces = [p.strip() for p in _RE_CLAUSE_SPLIT.split(note) if p and p.strip()]
    clauses: list[str] = []
    pending = ""
    for piece in pieces:
        if _RE_POLARITY_ONLY.match(piece):
            pending = f"{pending} {piece}".strip()
            continue
        clauses.append(f"{pending} {piece}".strip() if pending else piece)
        pending = ""
    if pending:
        raise _Unreadable(pending)
    if not clauses:
        raise _Unreadable(note)
    on_true: int | None = None
    on_false: int | None = None
    others: list[int] = []
    for clause in clauses:
        m = _RE_WHEN_AFTER.match(clause) or _RE_WHEN_BEFORE.match(clause)
        if m is None:
            raise _Unreadable(clause)
        target = _action_target(m.group("action").strip(" ,"), c)
        if m.group("other"):
            others.append(target)
        elif m.group("pos"):
            if on_true is not None:
                raise FlowError(
                    f"stage {c.stage}: the flow note '{note}' names the 'if satisfied' branch "
                    "twice"
                )
            on_true = target
        else:
            if on_false is not None:
                raise FlowError(
                    f"stage {c.stage}: the flow note '{note}' names the 'if not satisfied' "
                    "branch twice"
                )
            on_false = target
    for target in others:
        if on_true is None and on_false is not None:
            on_true = target
        elif on_false is None:
            on_false = target
        else:
            raise FlowError(
                f"stage {c.stage}: the flow note '{note}' has an 'otherwise' clause but both "
                "branches are already given"
            )
    if on_true is None and on_false is None:
        raise _Unreadable(note)
    return on_true, on_false


def _strip_condition(cond: str) -> str:
    """A condition without a leading "if" / "check whether" and trailing punctuation."""
    cond = _RE_COND_PREFIX.sub("", cond.strip(" ,;:")).strip(" ,;:")
    return cond.removeprefix("that ").strip()


def _guard(cond: str, target: int, c: _Ctx, limit: int | None = None) -> Flow:
    """``cond`` leads to ``target``: a forward target (or the end) waits for it on this stage,
    a backward target goes back while it holds."""
    cond = _strip_condition(cond)
    if not cond:
        raise _Unreadable("(empty condition)")
    if target > c.stage:
        return RepeatUntil(condition=cond, start=c.stage, exit=target, limit=limit)
    return Branch(condition=cond, if_true=target, if_false=c.stage + 1)


def _if_clauses(text: str, c: _Ctx) -> Flow | None:
    """``if COND, ACTION[; otherwise ACTION]`` / ``ACTION if COND[, else ACTION]`` / ``ACTION
    once COND``, or None when ``text`` has no such shape."""
    parts = [p for p in _RE_ELSE_SPLIT.split(text, maxsplit=1) if p and p.strip()]
    first = parts[0].strip(" ,")
    on_false: int | None = None
    if len(parts) == 2:
        m_else = _RE_ELSE_HEAD.match(parts[1].strip(" ,"))
        if m_else is None:
            return None
        trial = _Ctx(c.stage, c.count, [])
        try:
            on_false = _action_target(m_else.group("action"), trial)
        except _Unreadable:
            return None
        pending_explicit = trial.explicit
    else:
        pending_explicit = []
    cond: str | None = None
    on_true: int | None = None
    wait = False
    m = re.match(r"^(?P<kw>if|when|in case|once|after|as soon as|upon) (?P<rest>.+)$", first)
    if m:
        rest = m.group("rest")
        # Try every action word as the start of the action; the condition is what precedes it.
        for w in _RE_ACTION_WORD.finditer(rest):
            head, tail = rest[: w.start()].strip(" ,"), rest[w.start():]
            tail = re.sub(r"^then\s+", "", tail)
            if not head:
                continue
            target = _is_action(tail, c)
            if target is not None:
                cond, on_true = head.removesuffix(" then").strip(" ,"), target
                wait = m.group("kw") not in ("if", "when", "in case")
                if wait and _RE_GERUND.match(cond):
                    # "after closing the gripper, go to stage 5": a remark, not a condition.
                    return Goto(target) if target <= c.count else End()
                break
    else:
        m2 = re.match(r"^(?P<action>.+?),? (?:if|when|in case) (?P<cond>.+)$", first)
        m3 = _RE_WAIT_KW.match(first)
        if m2 is not None and (target := _is_action(m2.group("action"), c)) is not None:
            cond, on_true = m2.group("cond"), target
        elif m3 is not None and (target := _is_action(m3.group("action"), c)) is not None:
            if _RE_GERUND.match(m3.group("rest")):
                return None  # "go to stage 2 after closing the gripper": a remark
            cond, on_true, wait = m3.group("rest"), target, True
    if cond is None or on_true is None:
        return None
    cond = _strip_condition(cond)
    if not cond:
        return None
    c.explicit.extend(pending_explicit)
    if wait and on_false is None:
        return _guard(cond, on_true, c)
    return Branch(
        condition=cond,
        if_true=on_true,
        if_false=c.stage + 1 if on_false is None else on_false,
    )


def _cut_limit(text: str) -> tuple[str, int | None]:
    """``text`` without a trailing "(max 3 times)" remark, and that bound."""
    m = _RE_LIMIT.search(text)
    if m is None:
        return text, None
    n = _number(m.group("n"))
    if n < 1:
        raise FlowError(f"'{text}' bounds a repeat at {n} times; a bound must be ≥ 1")
    return text[: m.start()].rstrip(" ,;"), n


def _action_flow(head: str, c: _Ctx, names: tuple[str, ...], limit: int | None) -> Flow | None:
    """``head`` read as a complete flow on its own (forms 1–7), or None for a condition."""
    m = _RE_REPEAT_N.match(head)
    if m:
        count = (
            _number(m.group("n"))
            if m.group("n")
            else {"once": 1, "twice": 2, "thrice": 3}[m.group("word")]
        )
        if count < 1:
            raise FlowError(
                f"stage {c.stage}: '{head}' repeats {count} times; a repeat count must be ≥ 1 "
                "(it is the total number of executions)"
            )
        if m.group("one"):
            start = c.take(m.group("one"))
        elif m.group("a"):
            start, end = c.take(m.group("a")), int(m.group("b"))
            if end != c.stage:
                raise FlowError(
                    f"stage {c.stage}: '{head}' repeats stages {start} to {end}, but a repeat "
                    f"flow must end at the stage that carries it; write 'repeat stages {start} "
                    f"to {c.stage}' on stage {c.stage}, or move the flow to stage {end}"
                )
        else:
            start = c.stage
        return RepeatN(count=count, start=start)

    m = _RE_REPEAT_UNTIL.match(head)
    if m:
        start = c.take(m.group("one")) if m.group("one") else c.stage
        exit_ = c.take(m.group("exit")) if m.group("exit") else c.stage + 1
        return RepeatUntil(
            condition=_strip_condition(m.group("cond")), start=start, exit=exit_, limit=limit
        )

    m = _RE_RETRY.match(head)
    if m:
        start = c.take(m.group("k")) if m.group("k") else c.stage
        return RepeatUntil(STAGE_SUCCEEDED, start=start, exit=c.stage + 1, limit=limit)

    if _RE_END.match(head):
        return End()

    if _RE_GOTO.match(head) or _RE_GOTO_BARE.match(head):
        target = _action_target(head, c)
        return Goto(target) if target <= c.count else End()

    m = _RE_REPEAT_NAMED_UNTIL.match(head)
    if m:
        wanted = _norm(m.group("name"))
        known = [_norm(n) for n in names]
        if wanted not in known:
            listed = ", ".join(f"'{n}' (stage {i})" for i, n in enumerate(known, 1) if n)
            raise FlowError(
                f"stage {c.stage}: '{head}' repeats a stage named '{wanted}', but no stage has "
                f"that name; stages are named: {listed or '(no stage has a name)'}"
            )
        return RepeatUntil(
            condition=_strip_condition(m.group("cond")), start=known.index(wanted) + 1,
            exit=c.stage + 1, limit=limit,
        )

    flow = _if_clauses(head, c)
    if flow is not None:
        return flow

    # "go to stage 2 after closing the gripper": an action with a gerund remark.
    m_go = re.match(r"^(?P<go>.+?),? (?:after|before|by|while|once|upon) (?P<rest>\w+ing\b.*)$", head)
    if m_go:
        target_or_none = _is_action(m_go.group("go"), c)
        if target_or_none is not None:
            return Goto(target_or_none) if target_or_none <= c.count else End()

    if re.match(r"^(?:repeat|redo|goto|go to|retry)\b", head):
        # A repeat, retry or goto that matched none of the forms ("repeat this stage N times").
        raise _Unreadable(head)
    return None


def _parse(condition: str, note: str | None, c: _Ctx, names: tuple[str, ...]) -> Flow:
    """Read the texts; every stage number written out is appended to ``c.explicit``."""
    cond = _norm(condition)
    note_n = _norm(note) if note else ""
    # A "Stage i to Stage k" prefix of the condition (a trailing flow section's heading).
    m_tr = _RE_TRANSITION.match(cond)
    if m_tr:
        cond = m_tr.group("rest").strip(" :,-")
        note_n = f"go to stage {m_tr.group('dst')}" + (f"; {note_n}" if note_n else "")
    if not cond:
        # The whole rule may sit in the note: a goto or an end is all it can say alone.
        if note_n:
            flow = _action_flow(_norm(note_n.split(";")[0]), c, names, None)
            if isinstance(flow, Goto | End):
                return flow
        raise _Unreadable("(empty condition)")

    # Repeat forms and goto: a trailing parenthetical is a remark, e.g. "(360 degrees in total)".
    bounded, limit = _cut_limit(cond)
    head = bounded
    m_paren = _RE_TRAILING_PAREN.match(bounded)
    if m_paren and m_paren.group("head"):
        head = m_paren.group("head").rstrip(" .")

    flow = _action_flow(head, c, names, limit)
    if flow is None and head != bounded:
        flow = _action_flow(bounded, c, names, limit)
    if flow is not None:
        return flow

    # A condition: the note (or a parenthetical at the end of the condition) gives the branches.
    if not note_n and m_paren and m_paren.group("head"):
        inner = _norm(m_paren.group("inner"))
        trial = _Ctx(c.stage, c.count, [])
        try:
            on_true, on_false = _branch_note(inner, trial)
        except _Unreadable:
            pass
        else:
            c.explicit.extend(trial.explicit)
            return Branch(
                condition=_strip_condition(head),
                if_true=c.stage + 1 if on_true is None else on_true,
                if_false=c.stage + 1 if on_false is None else on_false,
            )
    cond_text = _strip_condition(bounded)
    if not cond_text:
        raise _Unreadable(cond)
    if not note_n:
        return RepeatUntil(condition=cond_text, start=c.stage, exit=c.stage + 1, limit=limit)
    # A transition note: "go to stage k", "Stage i to Stage k", "end the task".
    m_tr = _RE_TRANSITION.match(note_n)
    note_head = f"go to stage {m_tr.group('dst')}" if m_tr and not m_tr.group("rest") else note_n
    target = _is_action(note_head, c)
    if target is not None:
        return _guard(cond_text, target, c, limit)
    on_true, on_false = _branch_note(note_n, c)
    return Branch(
        condition=cond_text,
        if_true=c.stage + 1 if on_true is None else on_true,
        if_false=c.stage + 1 if on_false is None else on_false,
    )


def _validate(flow: Flow, stage: int, stage_count: int, source: str, explicit: list[int]) -> None:
    """Every stage number written out lies in 1..stage_count; a repeat goes backwards."""
    for target in explicit:
        if not 1 <= target <= stage_count + 1:
            raise FlowError(
                f"stage {stage}: flow constraint {source} names stage {target}, which does not "
                f"exist; valid stages are 1..{stage_count} (or stage {stage_count + 1}, one "
                "past the last, for the end of the program)"
            )
    if isinstance(flow, RepeatN | RepeatUntil) and flow.start > stage:
        raise FlowError(
            f"stage {stage}: flow constraint {source} repeats from stage {flow.start}, which comes "
            f"after it; a repeat goes back to this stage or an earlier one (1..{stage})"
        )


def parse_flow(
    flow: FlowConstraint | None,
    *,
    stage: int,
    stage_count: int,
    stage_names: tuple[str, ...] = (),
) -> Flow:
    """Read the flow constraint of 1-based ``stage`` of a ``stage_count``-stage program.

    ``stage_names`` (stage 1 first) lets "repeat 'tilt teapot' until …" name its stage.

    Raises:
        FlowError: the text matches none of :data:`ACCEPTED_FORMS` (the message lists them),
            or a target lies outside ``1..stage_count`` (the message names the range).
    """
    if not 1 <= stage <= stage_count:
        raise FlowError(f"stage {stage} does not exist; valid stages are 1..{stage_count}")
    if flow is None:
        return Next()
    source = f"'{flow.condition}'" + (f" ({flow.note})" if flow.note else "")
    ctx = _Ctx(stage, stage_count, [])
    try:
        parsed = _parse(flow.condition, flow.note, ctx, stage_names)
    except _Unreadable as exc:
        forms = "\n  - ".join(ACCEPTED_FORMS)
        raise FlowError(
            f"stage {stage}: cannot read flow constraint {source} (at '{exc}'); "
            f"accepted forms are:\n  - {forms}"
        ) from None
    _validate(parsed, stage, stage_count, source, ctx.explicit)
    if stage_count + 1 in ctx.explicit:
        log.info("stage %d: flow constraint %s names stage %d of a %d-stage program: read as "
                 "the end of the program", stage, source, stage_count + 1, stage_count)
        if isinstance(parsed, End):
            parsed = End(written=stage_count + 1)
    return parsed


def program_flows(program: TaskProgram) -> tuple[Flow, ...]:
    """The typed flow of every stage of ``program``, in stage order (index 0 is stage 1)."""
    n = len(program.stages)
    names = tuple(st.name for st in program.stages)
    return tuple(
        parse_flow(st.flow, stage=i, stage_count=n, stage_names=names)
        for i, st in enumerate(program.stages, 1)
    )
