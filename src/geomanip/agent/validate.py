"""The live check of a program text the user edits (it runs on every keystroke).

:func:`validate_program` never raises: every problem becomes a
:class:`~geomanip.agent.types.ProgramIssue` at the 1-based line (and column) of the text
where it is, so the page can mark it there. It reports, in line order:

1. **syntax** — what :func:`geomanip.program.text.parse_program` refuses, at the line and
   column of its :class:`~geomanip.errors.ProgramError`. The parser stops at the first error,
   so the line is then blanked (its line number kept) and the text parsed again, up to
   :data:`MAX_SYNTAX_ISSUES` times and while :data:`SYNTAX_BUDGET_S` lasts: several broken
   lines are all reported. Errors that only
   the blanking caused (a stage left with no tuples, a program left with no stages) are not.
2. **relations** — each constraint on its own through
   :func:`geomanip.constraints.relations.parse_relation` (what the typed compiler reads), so
   every unreadable description is reported, not only the first
   (:func:`geomanip.planning.llm_planner.check_relations` stops at the first).
3. **flows** — each stage's flow read by :func:`geomanip.execution.flow.parse_flow`, and its
   condition decided by the default predicates
   (:class:`~geomanip.execution.predicates.DefaultPredicates`, with the scene's objects when a
   scene is given), as :func:`~geomanip.planning.llm_planner.check_flows` does, per stage.
4. **scene** (with ``scene=``) — every part that is not the robot's resolves in the scene's
   vocabulary (:meth:`~geomanip.perception.selection.LabelSelector.resolve_part`); a part that
   matches nothing is an error listing the scene's objects; a part word the vocabulary does
   not know (the whole object is used instead) is a warning.

When the text parses, semantic issues are at the line of the tuple that holds the constraint
or flow (found by lexing the text: the text form is one tuple per line, continuation lines
allowed), else at the stage's header line. When it does not parse, the semantic checks still
run on the text with the broken lines blanked, so a typo on line 3 does not hide an
unreadable constraint on line 9; ``ok`` is then False and ``program`` None.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from geomanip.agent.types import ProgramIssue, Validation
from geomanip.errors import GeomanipError, ProgramError
from geomanip.program.build import build_text
from geomanip.program.ir import ConstraintKind, PartRef, TaskProgram
from geomanip.program.lexer import HeaderItem, Item, TupleItem, lex
from geomanip.program.normalize import normalize_text
from geomanip.program.vocab import TupleType

if TYPE_CHECKING:
    from geomanip.perception.selection import LabelSelector

log = logging.getLogger(__name__)

MAX_SYNTAX_ISSUES = 12
"""At most this many syntax errors are reported (each costs one more parse)."""

SYNTAX_BUDGET_S = 0.03
"""No further re-parse for more syntax errors starts after this many seconds (a long text
costs ~0.7 ms per tuple per parse, so the keystroke check stays bounded)."""

MAX_TEXT_CHARS = 200_000
"""A longer text is refused as a whole (an issue at line 0) without being parsed."""

_CONSEQUENCES = ("has no tuples", "has no stages", "the program is empty", "no stages found",
                 "has no stages under it")
"""Messages of errors the blanking of a broken line can cause by itself."""


@dataclass(frozen=True)
class StageLines:
    """Where a parsed stage is written in the text.

    Attributes:
        header: 1-based line of the stage's header.
        tuples: the stage's tuples as lexed, in text order.
    """

    header: int
    tuples: tuple[TupleItem, ...]


def validate_program(text: str, *, scene: LabelSelector | None = None,
                     code_fallback: bool = False) -> Validation:
    """The live check of ``text`` (see the module docstring). Never raises.

    Args:
        text: the program in the paper's text form, as the user typed it.
        scene: the scene's vocabulary; with it, every part must resolve in the scene.
        code_fallback: a cost mode with model-written code is on (``auto``/``code``): a
            constraint the typed compiler cannot read is a warning (it runs as code), not an
            error.

    Returns:
        ``Validation(ok, program, issues)``: ``ok`` when the text parses and has no issue of
        severity ``"error"``; ``program`` the parsed program (None when it does not parse);
        ``issues`` sorted by line.
    """
    try:
        return _validate(text, scene, code_fallback)
    except Exception as exc:  # the page must never break on what the user types
        log.exception("validate_program failed on a %d-character text", len(text or ""))
        return Validation(False, None, (ProgramIssue(0, 0, f"the program could not be checked: "
                                                           f"{type(exc).__name__}: {exc}"),))


def _validate(text: str, scene: LabelSelector | None, code_fallback: bool = False) -> Validation:
    if not isinstance(text, str):
        return Validation(False, None, (ProgramIssue(0, 0, "the program must be text"),))
    if len(text) > MAX_TEXT_CHARS:
        return Validation(False, None, (ProgramIssue(
            0, 0, f"the program is {len(text)} characters long; at most {MAX_TEXT_CHARS} are "
                  "checked (a program is a few stages of one tuple per line)"),))
    if "\x00" in text:
        text = text.replace("\x00", " ")
    syntax, program, items = _parse_all(text)
    issues = list(syntax)
    if program is not None:
        issues.extend(semantic_issues(program, items, scene=scene, code_fallback=code_fallback))
    issues.sort(key=lambda i: (i.line, i.column))
    ok = not syntax and not any(i.severity == "error" for i in issues)
    return Validation(ok, program if not syntax else None, tuple(issues))


def parse_with_items(text: str) -> tuple[TaskProgram, list[Item]]:
    """:func:`geomanip.program.text.parse_program` of ``text`` (one task), and the lexer
    items it was built from (lexed once: they place the stages at their lines).

    Raises:
        ProgramError: as ``parse_program``.
    """
    items = lex(text, markdown=False)
    located = build_text(items)
    if len(located) != 1:
        second = located[1].pos
        raise ProgramError(f"expected exactly one task, found {len(located)}; the second "
                           "starts here", second.line, second.column, "one task per program")
    return located[0].program, items


def _parse_all(text: str) -> tuple[list[ProgramIssue], TaskProgram | None, list[Item]]:
    """Syntax issues of ``text``, and the program of the text with its broken lines blanked
    (None when even that does not parse), with its lexer items."""
    lines = text.splitlines()
    issues: list[ProgramIssue] = []
    seen: set[int] = set()
    current = text
    t0 = time.perf_counter()
    for _ in range(MAX_SYNTAX_ISSUES + 1):
        try:
            program, items = parse_with_items(current)
            return issues, program, items
        except ProgramError as exc:
            message = _message(exc)
            consequence = bool(issues) and any(c in message for c in _CONSEQUENCES)
            if not consequence:
                issues.append(ProgramIssue(exc.line, exc.column, message))
            if consequence or exc.line < 1 or exc.line > len(lines) or exc.line in seen:
                return issues, None, []
            seen.add(exc.line)
            if len(issues) >= MAX_SYNTAX_ISSUES or time.perf_counter() - t0 > SYNTAX_BUDGET_S:
                return issues, None, []
            lines[exc.line - 1] = ""
            current = "\n".join(lines)
        except GeomanipError as exc:  # not expected from the parser; reported, not raised
            issues.append(ProgramIssue(0, 0, str(exc)))
            return issues, None, []
    return issues, None, []


def _message(exc: ProgramError) -> str:
    """The error's words without the "line L, column C: " prefix the issue carries apart."""
    text = str(exc)
    prefix = f"line {exc.line}, column {exc.column}: "
    return text[len(prefix):] if exc.line and text.startswith(prefix) else text


# ------------------------------------------------------------------------------ positions
def stage_lines(program: TaskProgram, items: Sequence[Item]) -> tuple[StageLines, ...]:
    """Where each stage of ``program`` (built from the lexer ``items``) is written: its
    header line and its tuples. Stages that cannot be placed get header line 0, no tuples."""
    headers = [i for i, it in enumerate(items) if isinstance(it, HeaderItem)]
    stage_headers = [i for i in headers if _is_stage_header(items, i)]
    if len(stage_headers) != len(program.stages):
        # an unusual layout: fall back to the last headers, one per stage
        stage_headers = headers[-len(program.stages):] if program.stages else []
    out: list[StageLines] = []
    for k in range(len(program.stages)):
        if k >= len(stage_headers):
            out.append(StageLines(0, ()))
            continue
        start = stage_headers[k]
        end = stage_headers[k + 1] if k + 1 < len(stage_headers) else len(items)
        tuples = tuple(it for it in items[start + 1:end] if isinstance(it, TupleItem))
        out.append(StageLines(items[start].pos.line, tuples))
    return tuple(out)


def _is_stage_header(items: Sequence[Item], i: int) -> bool:
    """The text parser's rule: a header is a stage when it says so or a tuple follows it."""
    it = items[i]
    assert isinstance(it, HeaderItem)
    if it.stage_marker:
        return True
    nxt = next((x for x in items[i + 1:] if isinstance(x, HeaderItem | TupleItem)), None)
    return isinstance(nxt, TupleItem)


def _tuple_type(kind: ConstraintKind) -> TupleType:
    return TupleType.SUBGOAL if kind is ConstraintKind.SUBGOAL else TupleType.PATH


def _find_tuple(where: StageLines, ttype: TupleType, description: str | None,
                used: set[int]) -> TupleItem | None:
    """The first unused tuple of ``ttype`` in the stage whose last string reads as
    ``description`` (any of the type when ``description`` is None)."""
    for t in where.tuples:
        if t.type is not ttype or id(t) in used:
            continue
        if description is None or (t.args and normalize_text(t.args[-1].value) == description):
            used.add(id(t))
            return t
    return None


# ------------------------------------------------------------------------------ checks
def semantic_issues(program: TaskProgram, items: Sequence[Item], *,
                    scene: LabelSelector | None = None,
                    code_fallback: bool = False) -> list[ProgramIssue]:
    """The relation, flow and scene issues of ``program`` built from the lexer ``items``
    (each at its line); see the module docstring. With ``code_fallback`` an unreadable
    relation is a warning: it will run as model-written cost code."""
    from geomanip.constraints.relations import parse_relation
    from geomanip.errors import RelationError

    where = stage_lines(program, items)
    issues: list[ProgramIssue] = []
    part_lines: dict[PartRef, tuple[int, int, int]] = {}  # part → (stage, line, column)
    for number, (st, loc) in enumerate(zip(program.stages, where, strict=True), start=1):
        used: set[int] = set()
        if st.grasp_target is not None:
            t = _find_tuple(loc, TupleType.GRASP, None, used)
            line, col = (t.pos.line, t.pos.column) if t else (loc.header, 0)
            part_lines.setdefault(st.grasp_target, (number, line, col))
        for c in st.constraints:
            t = _find_tuple(loc, _tuple_type(c.kind), c.description, used)
            line, col = (t.pos.line, t.pos.column) if t else (loc.header, 0)
            for r in c.refs:
                part_lines.setdefault(r.part_ref, (number, line, col))
            try:
                parse_relation(c)
            except RelationError as exc:
                if code_fallback:
                    first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                    issues.append(ProgramIssue(
                        line, col, f"stage {number} ({st.name!r}), {c.kind.value} constraint: "
                                   f"the typed compiler cannot read it ({first}); it runs as "
                                   "model-written cost code", severity="warning"))
                else:
                    issues.append(ProgramIssue(line, col, f"stage {number} ({st.name!r}), "
                                                          f"{c.kind.value} constraint: {exc}"))
            except GeomanipError as exc:
                issues.append(ProgramIssue(line, col, f"stage {number}: {exc}"))
    issues.extend(_flow_issues(program, where, scene))
    if scene is not None:
        issues.extend(_scene_issues(part_lines, scene))
    return issues


def _flow_issues(program: TaskProgram, where: Sequence[StageLines],
                 scene: LabelSelector | None) -> list[ProgramIssue]:
    from geomanip.execution.conditions import PredicateRegistry
    from geomanip.execution.flow import flow_condition, parse_flow
    from geomanip.execution.predicates import DefaultPredicates

    if not any(st.flow is not None for st in program.stages):
        return []
    registry = PredicateRegistry(sources=(DefaultPredicates.for_program(program, scene),))
    names = tuple(st.name for st in program.stages)
    n = len(program.stages)
    issues: list[ProgramIssue] = []
    for number, (st, loc) in enumerate(zip(program.stages, where, strict=True), start=1):
        if st.flow is None:
            continue
        t = _find_tuple(loc, TupleType.FLOW, None, set())
        line, col = (t.pos.line, t.pos.column) if t else (loc.header, 0)
        try:
            flow = parse_flow(st.flow, stage=number, stage_count=n, stage_names=names)
            condition = flow_condition(flow)
            if condition is not None and not registry.can_decide(condition):
                issues.append(ProgramIssue(line, col, registry.unknown_message(number, condition)
                                           + "; rewrite it as a supported predicate, or use a "
                                             "flow without a condition ('repeat this stage 3 "
                                             "times', 'go to stage K')"))
        except GeomanipError as exc:
            issues.append(ProgramIssue(line, col, str(exc)))
    return issues


def _scene_issues(part_lines: dict[PartRef, tuple[int, int, int]],
                  scene: LabelSelector) -> list[ProgramIssue]:
    issues: list[ProgramIssue] = []
    for part, (number, line, col) in part_lines.items():
        if part.is_robot:
            continue
        try:
            res = scene.resolve_part(part)
        except GeomanipError as exc:
            issues.append(ProgramIssue(line, col, f"stage {number}: {part.key!r} matches "
                                                  f"nothing in this scene: {exc}"))
            continue
        if res.fallback:
            issues.append(ProgramIssue(line, col, f"stage {number}: the scene knows no part "
                                                  f"{part.part!r} of the {res.object_name}; the "
                                                  f"whole object is used ({res.part_how})",
                                       severity="warning"))
    return issues
