"""From lexer items to :class:`~geomanip.program.ir.TaskProgram` s.

Shared rules (both modes):

* A stage is ``GRASP`` when it has a ``"grasp"`` tuple, ``RELEASE`` when it has a
  ``"release"`` tuple, else ``MOVE``; a stage cannot have both, nor two of either.
* ``<"grasp", "the handle of the teapot">`` takes exactly one string; ``""`` means close the
  gripper without grasping (``grasp_target=None``). ``<"release">`` takes none.
* ``<"sub-goal constraints", ref…, "description">`` and ``<"path constraints", …>`` take one or
  more strings: the last is the description (must not be empty), the others references
  (:func:`~geomanip.program.refs.parse_ref`).
* ``<"flow constraints", "condition">`` takes exactly one string; a stage has at most one.
* Every tuple belongs to the stage whose header precedes it; a tuple before any stage header
  is an error (there are no implicit stages). Stage numbers written in headers are ignored
  (the position decides).

Text mode (:func:`build_text`), for program files and printed programs:

* A quoted header is a stage when it says so ("stage", "(stage N)") or when the next header
  or tuple after it is a tuple; it is a task when the next one is a header indented deeper;
  anything else is an error (a task with no stages, a stage with no tuples).
* A stage belongs to the task above it when it is indented deeper than the task header;
  stages outside every task form an anonymous program (task ``""``).
* A prose line indented deeper than the open stage's header is an error (expected a tuple);
  a prose line at or left of it closes the stage.

Markdown mode (:func:`build_markdown`), for model answers:

* Headers have ranks (:mod:`~geomanip.program.lexer`). A header *owns* the tuples after it up
  to the next header of equal or higher rank. The stage rank ``R`` is the highest rank of a
  header owning tuples; headers of rank ``R`` owning tuples are the stages, lower-ranked
  headers and all prose are ignored, and a header of rank ≥ ``R`` owning nothing ("### Summary")
  ends the open stage.
* Task headers are "Task: …" lines, and quoted unmarked headers that own nothing and are
  followed by a stage header.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TypeVar

from geomanip.errors import ProgramError
from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    FlowConstraint,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.lexer import HeaderItem, Item, Pos, ProseItem, StrTok, TupleItem
from geomanip.program.normalize import normalize_text
from geomanip.program.refs import parse_part, parse_ref
from geomanip.program.vocab import TupleType

GRASP_FORM = '<"grasp", "the handle of the teapot"> or <"grasp", ""> (close without grasping)'
RELEASE_FORM = '<"release">'
CONSTRAINT_FORM = '<"sub-goal constraints", "ref 1", "ref 2", …, "the constraint in words">'
FLOW_FORM = '<"flow constraints", "the condition"> (go to stage N if satisfied; …)'
STAGE_FORM = '- "grasp the teapot" stage: (stage 1)'

_T = TypeVar("_T")


def _err(message: str, pos: Pos, expected: str) -> ProgramError:
    return ProgramError(message, pos.line, pos.column, expected)


def _message(exc: ProgramError) -> str:
    text = str(exc)
    tail = f" (expected {exc.expected})"
    return text[: -len(tail)] if exc.expected and text.endswith(tail) else text


def _read_at(read: Callable[[str], _T], tok: StrTok) -> _T:
    """``read(tok.value)``, its ProgramError re-raised at the token's position."""
    try:
        return read(tok.value)
    except ProgramError as exc:
        raise _err(_message(exc), tok.pos, exc.expected) from None


@dataclass
class _StageAcc:
    header: HeaderItem
    grasp: TupleItem | None = None
    target: PartRef | None = None
    release: TupleItem | None = None
    subgoals: list[Constraint] = field(default_factory=list)
    paths: list[Constraint] = field(default_factory=list)
    flow: FlowConstraint | None = None
    count: int = 0

    @property
    def label(self) -> str:
        n = self.header.number
        if self.header.name:
            return (
                f"stage {n} ({self.header.name!r})"
                if n is not None
                else f"stage {self.header.name!r}"
            )
        return f"stage {n}" if n is not None else "this stage"

    def add(self, t: TupleItem) -> None:
        self.count += 1
        n = len(t.args)
        if t.type is TupleType.GRASP:
            if n != 1:
                raise _err(f"a grasp tuple takes exactly one string, found {n}", t.pos, GRASP_FORM)
            if self.grasp is not None:
                raise _err(f"{self.label} has two grasp tuples", t.pos, "one grasp per stage")
            if self.release is not None:
                raise _err(f"{self.label} both releases and grasps", t.pos, "separate stages")
            self.grasp = t
            text = t.args[0].value
            self.target = _read_at(parse_part, t.args[0]) if normalize_text(text) else None
        elif t.type is TupleType.RELEASE:
            if n != 0:
                raise _err(f"a release tuple takes no strings, found {n}", t.pos, RELEASE_FORM)
            if self.release is not None:
                raise _err(f"{self.label} has two release tuples", t.pos, "one per stage")
            if self.grasp is not None:
                raise _err(f"{self.label} both grasps and releases", t.pos, "separate stages")
            self.release = t
        elif t.type is TupleType.FLOW:
            if n != 1:
                raise _err(f"a flow tuple takes exactly one string, found {n}", t.pos, FLOW_FORM)
            if self.flow is not None:
                raise _err(
                    f"{self.label} has a second flow constraint; a stage has at most one",
                    t.pos,
                    "a standalone stage for the second flow constraint",
                )
            cond = normalize_text(t.args[0].value)
            if not cond:
                raise _err("the flow condition is empty", t.args[0].pos, FLOW_FORM)
            self.flow = FlowConstraint(cond, t.note)
        else:
            kind = ConstraintKind.SUBGOAL if t.type is TupleType.SUBGOAL else ConstraintKind.PATH
            if n == 0:
                raise _err(
                    f"a {kind.value} constraint tuple needs references and a description",
                    t.pos,
                    CONSTRAINT_FORM,
                )
            desc = normalize_text(t.args[-1].value)
            if not desc:
                raise _err(
                    "the constraint's description (its last string) is empty",
                    t.args[-1].pos,
                    CONSTRAINT_FORM,
                )
            refs = tuple(_read_at(parse_ref, a) for a in t.args[:-1])
            c = Constraint(kind, refs, desc, t.note)
            (self.subgoals if kind is ConstraintKind.SUBGOAL else self.paths).append(c)

    def finish(self) -> Stage:
        if self.count == 0:
            raise _err(
                f"{self.label} has no tuples",
                self.header.pos,
                'at least one tuple such as <"grasp", "…"> under the stage header',
            )
        kind = (
            StageKind.GRASP
            if self.grasp is not None
            else StageKind.RELEASE
            if self.release is not None
            else StageKind.MOVE
        )
        return Stage(
            name=self.header.name,
            kind=kind,
            grasp_target=self.target,
            subgoals=tuple(self.subgoals),
            paths=tuple(self.paths),
            flow=self.flow,
        )


@dataclass(frozen=True)
class Located:
    """A program, where it starts in the input (its task header or first stage header), and
    whether some tuple was placed by the stage it names rather than by the header above it."""

    program: TaskProgram
    pos: Pos
    redirected: bool = False


@dataclass
class _ProgAcc:
    header: HeaderItem | None
    stages: list[_StageAcc] = field(default_factory=list)
    first: Pos | None = None
    pending: list[TupleItem] = field(default_factory=list)
    redirected: bool = False

    def add(self, stage: _StageAcc) -> None:
        if self.first is None:
            self.first = stage.header.pos
        self.stages.append(stage)

    def resolve(self, number: int) -> _StageAcc | None:
        """The stage written as ``number``: by the numbers its headers carry when every stage
        header has one, else by position (1-based)."""
        if self.stages and all(a.header.number is not None for a in self.stages):
            return next((a for a in self.stages if a.header.number == number), None)
        return self.stages[number - 1] if 1 <= number <= len(self.stages) else None

    def place(self, t: TupleItem, under: _StageAcc | None) -> None:
        """Add a tuple that names its stage now if that stage exists, else at the end."""
        assert t.stage_ref is not None
        target = self.resolve(t.stage_ref.number)
        if target is None:
            self.pending.append(t)
            return
        if target is not under:
            self.redirected = True
        target.add(_with_transition(t))

    def _stage_numbers(self) -> str:
        if self.stages and all(a.header.number is not None for a in self.stages):
            return ", ".join(str(a.header.number) for a in self.stages)
        return f"1..{len(self.stages)}" if self.stages else "none"

    def finish(self) -> Located:
        pos = self.header.pos if self.header else self.first or Pos(1, 1)
        for t in self.pending:
            assert t.stage_ref is not None
            target = self.resolve(t.stage_ref.number)
            if target is None:
                raise _err(
                    f"the tuple names stage {t.stage_ref.number}, but the program's stages "
                    f"are {self._stage_numbers()}",
                    t.stage_ref.pos,
                    "a stage number the answer defines with a stage header",
                )
            self.redirected = True
            target.add(_with_transition(t))
        if not self.stages:
            raise _err("the task has no stages", pos, "stage headers indented under the task")
        stages = tuple(a.finish() for a in self.stages)
        return Located(
            TaskProgram(self.header.name if self.header else "", stages), pos, self.redirected
        )


def transition_note(target: int, note: str | None) -> str:
    """The note of a flow written "Stage N to Stage ``target``": the note as written when it
    names a stage, else ``"go to stage <target>"``.

    A plain "go to stage K" beside a condition is what the model means by "Stage N to Stage K:
    <condition>": wait for the condition in stage N, then go to K (forward), or go back to K
    when it holds (backward) -- see :mod:`geomanip.execution.flow`. "go to stage K if
    satisfied" would leave the not-satisfied branch to the next stage, i.e. K again when K is
    the next stage, so the condition could change nothing. A remark that names no stage is a
    comment of the model's and is not kept (the flow reader could not read it beside the
    transition).
    """
    if note is not None and re.search(r"\bstage\b", note):
        return note
    return f"go to stage {target}"


def _with_transition(t: TupleItem) -> TupleItem:
    if t.type is TupleType.FLOW and t.stage_ref is not None and t.stage_ref.target is not None:
        return replace(t, note=transition_note(t.stage_ref.target, t.note))
    return t


def _outside(t: TupleItem) -> ProgramError:
    what = "a flow constraint" if t.type is TupleType.FLOW else "a tuple"
    return _err(f"{what} outside any stage", t.pos, f"a stage header before it, like {STAGE_FORM}")


def _no_stages(items: list[Item]) -> ProgramError:
    if not items:
        return ProgramError("the program is empty", 1, 1, f"a stage header like {STAGE_FORM}")
    first = items[0].pos
    return _err("no stages found", first, f"a stage header like {STAGE_FORM}, then tuples")


def _classify_text(items: list[Item]) -> dict[int, str]:
    roles: dict[int, str] = {}
    for i, it in enumerate(items):
        if not isinstance(it, HeaderItem):
            continue
        if it.stage_marker:
            roles[i] = "stage"
            continue
        nxt = next((x for x in items[i + 1 :] if not isinstance(x, ProseItem)), None)
        if isinstance(nxt, TupleItem):
            roles[i] = "stage"
        elif isinstance(nxt, HeaderItem) and nxt.indent > it.indent:
            roles[i] = "task"
        elif it.colon:
            raise _err(
                f"the task {it.name!r} has no stages under it",
                it.pos,
                "stage headers indented deeper than the task header",
            )
        else:
            raise _err(f"the stage {it.name!r} has no tuples", it.pos, "tuples under the header")
    return roles


def build_text(items: list[Item]) -> list[Located]:
    """Programs of a text-mode input, in order; see the module docstring."""
    roles = _classify_text(items)
    progs: list[_ProgAcc] = []
    prog: _ProgAcc | None = None
    stage: _StageAcc | None = None

    def close() -> None:
        nonlocal stage
        if stage is not None:
            assert prog is not None
            prog.add(stage)
            stage = None

    for i, it in enumerate(items):
        if isinstance(it, HeaderItem):
            close()
            if roles[i] == "task":
                prog = _ProgAcc(it)
                progs.append(prog)
                continue
            inside = prog is not None and (prog.header is None or it.indent > prog.header.indent)
            if not inside:
                prog = _ProgAcc(None)
                progs.append(prog)
            stage = _StageAcc(it)
        elif isinstance(it, TupleItem):
            if stage is None:
                raise _outside(it)
            stage.add(it)
        elif stage is not None:
            if it.indent > stage.header.indent:
                raise _err(
                    f"unexpected text inside {stage.label}: {it.text[:40]!r}",
                    it.pos,
                    "a tuple <…> (prose is only read in Markdown mode)",
                )
            close()
    close()
    if not progs:
        raise _no_stages(items)
    return [p.finish() for p in progs]


def _owns(items: list[Item], i: int, rank: int) -> bool:
    """Does header ``i`` own a tuple: one after it before the next header of rank ≥ ``rank``,
    or, for a numbered stage header, one anywhere later in its task naming its number?"""
    own = items[i]
    number = own.number if isinstance(own, HeaderItem) else None
    for x in items[i + 1 :]:
        if isinstance(x, TupleItem) and (x.stage_ref is None or x.stage_ref.number == number):
            return True
        if isinstance(x, HeaderItem) and (x.task_marker or x.rank >= rank):
            break
    if number is None:
        return False
    for x in items[i + 1 :]:
        if isinstance(x, HeaderItem) and x.task_marker:
            return False
        if isinstance(x, TupleItem) and x.stage_ref is not None and x.stage_ref.number == number:
            return True
    return False


def build_numbered(
    stages: Sequence[tuple[HeaderItem, Sequence[TupleItem]]], task: str = ""
) -> TaskProgram:
    """A program from stages given directly, each a header and its tuples, in order (the code
    form, :mod:`geomanip.program.codeform`). The per-stage rules are the shared ones."""
    if not stages:
        raise ProgramError("the program has no stages", 1, 1, f"a stage header like {STAGE_FORM}")
    out: list[Stage] = []
    for header, tuples in stages:
        acc = _StageAcc(header)
        for t in tuples:
            acc.add(t)
        out.append(acc.finish())
    return TaskProgram(normalize_text(task), tuple(out))


_GROUPING_WORDS = frozenset(
    {
        "stages", "stage", "steps", "step", "plan", "program", "breakdown", "overview", "solution",
        "sequence", "phases", "subtasks", "sub-tasks", "subgoals", "sub-goals", "outline",
    }
)  # fmt: skip
"""Words of a heading that names the list of stages rather than one stage."""
_GROUPING_FILLER = frozenset(
    {
        "the", "a", "of", "and", "with", "in", "order", "my", "our", "proposed", "final", "full",
        "detailed", "complete", "task", "manipulation", "constraint", "constraints", "their",
        "program", "answer", "list", "geometric", "here", "is", "are", "for", "this",
    }
)  # fmt: skip


def _is_grouping(items: list[Item], i: int) -> bool:
    """Header ``i`` only groups the stage headers below it ("## Stages" over "1. **Grasp** —
    …", "## Plan" over "### Grasp the ball"): no stage marker, a name made of grouping words
    ("stages", "steps", "plan", …), no tuple of its own before its first sub-header, and at
    least two lower-ranked sub-headers that own tuples."""
    h = items[i]
    if not isinstance(h, HeaderItem) or h.stage_marker or h.task_marker or h.number is not None:
        return False
    words = [w.strip(":.,;!()") for w in h.name.lower().split()]
    if not words or not any(w in _GROUPING_WORDS for w in words):
        return False
    if not all(w in _GROUPING_WORDS or w in _GROUPING_FILLER for w in words):
        return False
    children = 0
    for j in range(i + 1, len(items)):
        x = items[j]
        if isinstance(x, TupleItem):
            if children == 0 and x.stage_ref is None:
                return False
            continue
        if isinstance(x, HeaderItem):
            if x.task_marker or x.rank >= h.rank:
                break
            if _owns(items, j, x.rank):
                children += 1
    return children >= 2


def build_markdown(items: list[Item]) -> list[Located]:
    """Programs of a Markdown answer, in order; see the module docstring."""
    grouping = {i for i, it in enumerate(items) if isinstance(it, HeaderItem) and _is_grouping(items, i)}
    owners = [
        it.rank
        for i, it in enumerate(items)
        if isinstance(it, HeaderItem) and not it.task_marker and i not in grouping and _owns(items, i, it.rank)
    ]
    tuples = [it for it in items if isinstance(it, TupleItem)]
    if not owners:
        if tuples:
            raise _outside(tuples[0])
        raise _no_stages(items)
    top = max(owners)
    roles: dict[int, str] = {}
    for i, it in enumerate(items):
        if not isinstance(it, HeaderItem):
            continue
        if it.task_marker:
            roles[i] = "task"
        elif i in grouping:
            roles[i] = "end"  # a boundary for the header above it, never a stage
        elif it.rank == top and _owns(items, i, top):
            roles[i] = "stage"
        elif it.rank >= top:
            roles[i] = "end"
    for i, it in enumerate(items):
        if (
            isinstance(it, HeaderItem)
            and it.quoted
            and not it.stage_marker
            and roles.get(i) != "stage"
            and not _owns(items, i, it.rank)
        ):
            nxt = next((j for j in range(i + 1, len(items)) if roles.get(j) == "stage"), None)
            between = range(i + 1, nxt) if nxt is not None else range(0)
            if nxt is not None and not any(roles.get(j) in ("task", "end") for j in between):
                roles[i] = "task"
    progs: list[_ProgAcc] = []
    prog: _ProgAcc | None = None
    stage: _StageAcc | None = None
    for i, it in enumerate(items):
        role = roles.get(i)
        if isinstance(it, TupleItem):
            if it.stage_ref is not None:
                if prog is None:
                    prog = _ProgAcc(None)
                    progs.append(prog)
                prog.place(it, stage)
                continue
            if stage is None:
                raise _outside(it)
            stage.add(it)
        elif role is not None:
            stage = None
            if role == "task":
                prog = _ProgAcc(it)  # type: ignore[arg-type]
                progs.append(prog)
            elif role == "stage":
                if prog is None:
                    prog = _ProgAcc(None)
                    progs.append(prog)
                stage = _StageAcc(it)  # type: ignore[arg-type]
                prog.add(stage)
    return [p.finish() for p in progs if p.stages or p.pending]
