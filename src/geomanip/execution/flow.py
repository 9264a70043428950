"""Interpret a stage's flow constraint into a typed transition rule.

The paper writes a flow constraint as ``<"flow constraints", "condition"> (note)``. The IR keeps
the two texts (:class:`geomanip.program.ir.FlowConstraint`: ``condition`` and ``note``); this
module reads them into one of five typed flows, with every stage number resolved to an absolute,
1-based stage:

========================  ==================================================================
flow                      meaning after the stage has executed
========================  ==================================================================
:class:`Next`             no flow constraint: go on to the next stage.
:class:`Goto`             go to stage ``target`` unconditionally.
:class:`RepeatN`          the body ``start .. this stage`` executes ``count`` times **in
                          total**, then go on. "repeat this stage 12 times" = 12 executions
                          (the paper's orbit: 12 × 30° = 360°), not 1 + 12
                          (the paper's chapter-3 counter code, ``if CNT < N: CNT += 1;
                          return i``, would run N + 1 times; we follow the orbit's sum).
:class:`Branch`           ask ``condition``; go to ``if_true`` when it holds, ``if_false``
                          when not. A branch the note leaves out means the next stage.
:class:`RepeatUntil`      ask ``condition``; when it holds go to ``exit`` (normally the next
                          stage), otherwise go back to ``start`` (normally this stage).
========================  ==================================================================

Accepted phrasings (case, articles, "goto"/"go to", a trailing full stop and a trailing
parenthetical remark in a repeat form are all ignored):

* ``repeat this stage 12 times``, ``repeat this stage for 12 times (360 degrees in total)``,
  ``repeat stage 2 for 3 times``, ``repeat stages 2 to 3 for 3 times``, ``repeat this stage
  twice``; numbers as digits or words up to twenty.
* ``repeat this stage until the box reaches the table edge``, ``repeat stage 2 until …``,
  ``… until the cup is filled, then go to stage 5``.
* ``repeat 'tilt teapot' until the cup is filled`` (a stage named in quotes; the paper's task
  decomposition example), given the stage names.
* ``go to stage 4``, ``goto the next stage``.
* any other condition text with a branch note: ``go to stage 3 if satisfied; goto stage 4 if
  not satisfied``, ``go to stage 3 if satisfied; repeat stage 2 if not``, ``goto stage 5 if
  not satisfied``, ``if satisfied go to stage 3, otherwise go to stage 2``. The clauses are
  separated by ``;`` or ``,``; a clause is an action (``go to stage k``, ``go to the next
  stage``, ``repeat this stage``, ``repeat stage k``) and a polarity (``if satisfied`` /
  ``if true`` / ``if yes`` or ``if not satisfied`` / ``if not`` / ``if false`` / ``if no``,
  or ``otherwise`` / ``else`` for the branch not yet given), in either order. The note may
  also sit in parentheses at the end of the condition text itself.
* any other condition text **without** a note: the paper's "repeat until the cup is filled"
  reading (appendix, chapter 3): :class:`RepeatUntil` on this stage, exit to the next.

The notes are read **literally**. The paper's teapot example (stage 3, "the cup is filled with
water", "go to stage 3 if satisfied; goto stage 4 if not satisfied") thus tilts again when the
cup *is* filled and goes on to placing the teapot when it is not — the reverse of what the task
means; the paper's own code for the same condition (chapter 3) returns ``i+1`` on "yes" and
``i`` on "no". We do not second-guess a note: a program that wants "repeat until filled" writes
the condition without a note, or "go to stage 4 if satisfied; repeat this stage if not".

Targets are validated against the program's stage count: an explicit stage number must lie in
``1 .. stage_count``; "the next stage" of the last stage resolves to ``stage_count + 1``, which
means "the program ends" (:func:`is_end`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from geomanip.errors import FlowError
from geomanip.program.ir import FlowConstraint, TaskProgram

ACCEPTED_FORMS: tuple[str, ...] = (
    '"repeat this stage N times" / "repeat this stage for N times (remark)"',
    '"repeat stage K for N times" / "repeat stages K to THIS for N times"',
    '"repeat this stage until CONDITION" / "repeat stage K until CONDITION, then go to stage J"',
    '"go to stage K" / "go to the next stage"',
    '"CONDITION" with note "go to stage K if satisfied; go to stage J if not satisfied" '
    '(either branch may be left out: it then means the next stage; "repeat this stage", '
    '"repeat stage K" and "otherwise ..." are accepted as clauses)',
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

    Equivalent to ``Branch(condition, if_true=exit, if_false=start)``; kept distinct because
    it is the paper's "repeat … until" reading of a bare condition.
    """

    condition: str
    start: int
    exit: int

    def describe(self) -> str:
        return f"repeat from stage {self.start} until '{self.condition}', then stage {self.exit}"


Flow = Next | Goto | RepeatN | Branch | RepeatUntil
"""A typed flow rule; every stage number in it is absolute and 1-based."""


def is_end(target: int, stage_count: int) -> bool:
    """True when ``target`` means "the program ends" (one past the last stage)."""
    return target == stage_count + 1


def flow_targets(flow: Flow, stage: int) -> tuple[int, ...]:
    """Every stage ``flow`` (carried by ``stage``) can transfer to, in a fixed order."""
    if isinstance(flow, Next):
        return (stage + 1,)
    if isinstance(flow, Goto):
        return (flow.target,)
    if isinstance(flow, RepeatN):
        return (flow.start, stage + 1)
    if isinstance(flow, Branch):
        return (flow.if_true, flow.if_false)
    return (flow.start, flow.exit)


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
_NEXT = rf"(?:(?:the )?(?:next|following) {_STAGE_WORD})"
_GO = r"(?:go ?to|goto|go back to|jump(?: back)? to|return to|back to|proceed to|move on to|continue (?:to|with)|transit(?:ion)? to|enter)"

_RE_REPEAT_N = re.compile(
    rf"^(?:repeat|redo|do)(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<one>\d+)"
    rf"| {_STAGE_WORD}s (?P<a>\d+) (?:to|through|-|and) (?P<b>\d+))?"
    rf"(?: (?:for )?(?P<n>{_NUM}) times?| (?P<word>once|twice|thrice))$"
)
_RE_REPEAT_UNTIL = re.compile(
    rf"^(?:repeat|keep repeating|redo)(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<one>\d+))?"
    rf" until (?P<cond>.+?)"
    rf"(?:,? (?:and )?then (?:{_GO} )?(?:(?P<exitnext>{_NEXT})|{_STAGE_WORD} (?P<exit>\d+)))?$"
)
_RE_REPEAT_NAMED_UNTIL = re.compile(
    r"^repeat (?:the )?(?:stage )?['\"‘“](?P<name>[^'\"’”]+)['\"’”](?: stage)? until (?P<cond>.+)$"
)
_RE_GOTO = re.compile(rf"^{_GO} (?:(?P<next>{_NEXT})|{_STAGE_WORD} (?P<k>\d+))$")

_POS = r"(?:satisfied|met|true|yes|holds|fulfilled|done)"
_NEG = r"(?:not satisfied|unsatisfied|not met|not true|false|no|not|not fulfilled|not done|it does not hold|does not hold)"
_SUBJ = r"(?:(?:it|the condition|this|that|the constraint)(?: is)? |is )?"
_RE_WHEN_AFTER = re.compile(
    rf"^(?P<action>.+?),? (?:(?:if|when) {_SUBJ}(?:(?P<neg>{_NEG})|(?P<pos>{_POS}))|(?P<other>otherwise|else))$"
)
_RE_WHEN_BEFORE = re.compile(
    rf"^(?:(?:if|when) {_SUBJ}(?:(?P<neg>{_NEG})|(?P<pos>{_POS}))|(?P<other>otherwise|else)),?(?: then)? (?P<action>.+)$"
)
_RE_ACTION_GOTO = _RE_GOTO
_RE_ACTION_REPEAT = re.compile(
    rf"^(?:repeat|redo|stay(?: in| at)?|loop back to|go back to)(?: (?P<this>{_THIS})| {_STAGE_WORD} (?P<k>\d+))?$"
)
_RE_ACTION_ON = re.compile(rf"^(?:continue|proceed|move on|go on)(?: (?:to|with) {_NEXT})?$")
_RE_POLARITY_ONLY = re.compile(
    rf"^(?:(?:if|when) {_SUBJ}(?:{_NEG}|{_POS})|otherwise|else)(?: then)?$"
)
_RE_CLAUSE_SPLIT = re.compile(
    r"\s*[;,]\s*|\s+(?=(?:otherwise|else)\b)"
    r"|\s+(?:and|or)\s+(?=(?:go|goto|repeat|jump|return|proceed|continue|stay|move|if|when|otherwise|else)\b)"
)
_RE_TRAILING_PAREN = re.compile(r"^(?P<head>.*?)\s*\((?P<inner>[^()]*)\)$")


def _norm(text: str) -> str:
    """Lower case, single spaces, no surrounding quotes, parentheses or final full stop."""
    t = " ".join(text.strip().lower().split())
    t = t.strip("\"'`“”‘’ ")
    while t.startswith("(") and t.endswith(")") and t.count("(") == 1:
        t = t[1:-1].strip()
    return t.rstrip(".").strip()


def _number(text: str) -> int:
    return int(text) if text.isdigit() else _NUMBER_WORDS[text]


class _Unreadable(Exception):
    """Internal: a piece of flow text matched none of the grammars."""


def _action_target(action: str, stage: int, explicit: list[int]) -> int:
    """The absolute target of one branch action ("go to stage 3", "repeat this stage")."""
    m = _RE_ACTION_GOTO.match(action)
    if m:
        if m.group("next"):
            return stage + 1
        explicit.append(int(m.group("k")))
        return explicit[-1]
    m = _RE_ACTION_REPEAT.match(action)
    if m:
        if m.group("k"):
            explicit.append(int(m.group("k")))
            return explicit[-1]
        return stage
    if _RE_ACTION_ON.match(action):
        return stage + 1
    raise _Unreadable(action)


def _branch_note(note: str, stage: int, explicit: list[int]) -> tuple[int | None, int | None]:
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
        target = _action_target(m.group("action").strip(" ,"), stage, explicit)
        if m.group("other"):
            others.append(target)
        elif m.group("pos"):
            if on_true is not None:
                raise FlowError(
                    f"stage {stage}: the flow note '{note}' names the 'if satisfied' branch twice"
                )
            on_true = target
        else:
            if on_false is not None:
                raise FlowError(
                    f"stage {stage}: the flow note '{note}' names the 'if not satisfied' branch "
                    "twice"
                )
            on_false = target
    for target in others:
        if on_true is None and on_false is not None:
            on_true = target
        elif on_false is None:
            on_false = target
        else:
            raise FlowError(
                f"stage {stage}: the flow note '{note}' has an 'otherwise' clause but both "
                "branches are already given"
            )
    if on_true is None and on_false is None:
        raise _Unreadable(note)
    return on_true, on_false


def _parse(
    condition: str, note: str | None, stage: int, explicit: list[int], names: tuple[str, ...]
) -> Flow:
    """Read the texts; every stage number written out is appended to ``explicit``."""
    cond = _norm(condition)
    note_n = _norm(note) if note else ""
    if not cond:
        # The whole rule may sit in the note: a plain goto is all it can say without a condition.
        if note_n and _RE_GOTO.match(note_n):
            return Goto(_action_target(note_n, stage, explicit))
        raise _Unreadable("(empty condition)")

    # Repeat forms and goto: a trailing parenthetical is a remark, e.g. "(360 degrees in total)".
    head = cond
    m_paren = _RE_TRAILING_PAREN.match(cond)
    if m_paren and m_paren.group("head"):
        head = m_paren.group("head").rstrip(" .")

    m = _RE_REPEAT_N.match(head)
    if m:
        count = (
            _number(m.group("n"))
            if m.group("n")
            else {"once": 1, "twice": 2, "thrice": 3}[m.group("word")]
        )
        if count < 1:
            raise FlowError(
                f"stage {stage}: '{condition}' repeats {count} times; a repeat count must be ≥ 1 "
                "(it is the total number of executions)"
            )
        if m.group("one"):
            start = int(m.group("one"))
            explicit.append(start)
        elif m.group("a"):
            start, end = int(m.group("a")), int(m.group("b"))
            explicit.append(start)
            if end != stage:
                raise FlowError(
                    f"stage {stage}: '{condition}' repeats stages {start} to {end}, but a repeat "
                    f"flow must end at the stage that carries it; write 'repeat stages {start} to "
                    f"{stage}' on stage {stage}, or move the flow to stage {end}"
                )
        else:
            start = stage
        return RepeatN(count=count, start=start)

    m = _RE_REPEAT_UNTIL.match(head) or _RE_REPEAT_UNTIL.match(cond)
    if m:
        start = int(m.group("one")) if m.group("one") else stage
        exit_ = int(m.group("exit")) if m.group("exit") else stage + 1
        explicit.extend(int(g) for g in (m.group("one"), m.group("exit")) if g)
        return RepeatUntil(condition=m.group("cond").strip(), start=start, exit=exit_)

    if _RE_GOTO.match(head):
        return Goto(_action_target(head, stage, explicit))

    m = _RE_REPEAT_NAMED_UNTIL.match(head)
    if m:
        wanted = _norm(m.group("name"))
        known = [_norm(n) for n in names]
        if wanted not in known:
            listed = ", ".join(f"'{n}' (stage {i})" for i, n in enumerate(known, 1) if n)
            raise FlowError(
                f"stage {stage}: '{condition}' repeats a stage named '{wanted}', but no stage has "
                f"that name; stages are named: {listed or '(no stage has a name)'}"
            )
        return RepeatUntil(
            condition=m.group("cond").strip(), start=known.index(wanted) + 1, exit=stage + 1
        )

    if re.match(r"^(?:repeat|redo|goto|go to)\b", head):
        # A repeat or goto that matched none of the forms (e.g. "repeat this stage N times").
        raise _Unreadable(head)

    # A condition: the note (or a parenthetical at the end of the condition) gives the branches.
    if not note_n and m_paren and m_paren.group("head"):
        try:
            inner_explicit: list[int] = []
            on_true, on_false = _branch_note(_norm(m_paren.group("inner")), stage, inner_explicit)
        except _Unreadable:
            pass
        else:
            explicit.extend(inner_explicit)
            return Branch(
                condition=head,
                if_true=stage + 1 if on_true is None else on_true,
                if_false=stage + 1 if on_false is None else on_false,
            )
    if not note_n:
        return RepeatUntil(condition=cond, start=stage, exit=stage + 1)
    on_true, on_false = _branch_note(note_n, stage, explicit)
    return Branch(
        condition=cond,
        if_true=stage + 1 if on_true is None else on_true,
        if_false=stage + 1 if on_false is None else on_false,
    )


def _validate(flow: Flow, stage: int, stage_count: int, source: str, explicit: list[int]) -> None:
    """Every stage number written out lies in 1..stage_count; a repeat goes backwards."""
    for target in explicit:
        if not 1 <= target <= stage_count:
            raise FlowError(
                f"stage {stage}: flow constraint {source} names stage {target}, which does not "
                f"exist; valid stages are 1..{stage_count}"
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
    explicit: list[int] = []
    try:
        parsed = _parse(flow.condition, flow.note, stage, explicit, stage_names)
    except _Unreadable as exc:
        forms = "\n  - ".join(ACCEPTED_FORMS)
        raise FlowError(
            f"stage {stage}: cannot read flow constraint {source} (at '{exc}'); "
            f"accepted forms are:\n  - {forms}"
        ) from None
    _validate(parsed, stage, stage_count, source, explicit)
    return parsed


def program_flows(program: TaskProgram) -> tuple[Flow, ...]:
    """The typed flow of every stage of ``program``, in stage order (index 0 is stage 1)."""
    n = len(program.stages)
    names = tuple(st.name for st in program.stages)
    return tuple(
        parse_flow(st.flow, stage=i, stage_count=n, stage_names=names)
        for i, st in enumerate(program.stages, 1)
    )
