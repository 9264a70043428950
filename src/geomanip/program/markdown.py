"""Reading the constraint program out of a model answer, whatever layout the model chose.

:func:`read_answer` recognises five layouts, tried in this order, and reports which one it
read (:attr:`Reading.layout`, also :func:`layout_of`):

``"json"``
    The JSON form (:mod:`geomanip.program.jsonform`): the whole answer is one JSON object, or
    a fenced block (```` ```json ````, or untagged) holds one, with a ``"stages"`` key. It is
    read by :func:`~geomanip.program.jsonform.program_from_json` (schema errors are reported
    at the block's first line). JSON that does not decode is reported only when no other
    layout finds a program.
``"code"``
    The paper's cost-code form (:mod:`geomanip.program.codeform`): the answer defines
    functions and has no tuple outside code; the tuples come from the functions' docstrings,
    comments and ``grasp("…")`` / ``release()`` calls. Prose before fenced or unfenced code
    is skipped.
``"trailing-flows"``
    Markdown in which some tuple names its stage and was placed there rather than under the
    header above it (flow constraints gathered at the end: "Stage 1 to Stage 2: <…>",
    "- Stage 3: <…>", "**Flow (stage 2):** <…>", "After stage 3: <…>", "Stage 2 path
    constraints: <…>"; see :mod:`geomanip.program.stageref` and the lexer).
``"text"``
    The paper's text form exactly (:func:`~geomanip.program.text.parse_programs` reads the
    answer and gives the same program).
``"markdown"``
    Anything else the Markdown reader accepts.

When an answer has both tuples outside code and code (a program followed by its cost code),
the tuples win and the code lines are ignored.

The Markdown reader keeps the tuples and the headers that own them and ignores the rest:

* code-fence lines (```` ``` ````, ``~~~``) are dropped, their contents read like any line;
* every tuple ``<"…", …>`` anywhere on a line is read by the same lexer as the text form
  (:mod:`geomanip.program.lexer`), so a malformed tuple is still an error with its position;
  tuples may be bold, in backticks, split over lines, with curly or single quotes and a
  trailing comma;
* headers are ranked (list item < bold line < ``#`` heading < quoted name < explicit
  "Stage N" marker — "## Stage 1: Grasp", "Stage 1 — grasp", "**Stage 1:** grasp",
  "1. **Grasp the ball** (stage 1)", Unicode dashes included); the highest rank that owns
  tuples defines the stages (:func:`geomanip.program.build.build_markdown`); weaker headers,
  section labels such as "**Sub-goal constraints:**" and all prose are ignored;
* a tuple that names its stage ("Stage 2: <…>", or under a label line "Stage 1 → Stage 2")
  goes to that stage — the stage whose header carries that number when every stage header is
  numbered, else the stage at that position; "Stage N to Stage M" on a flow keeps the target
  in the note (``go to stage M``) unless the note already names a stage; a
  tuple that names no stage goes to the stage whose header precedes it; a stage still has at
  most one flow constraint;
* "Task: …" lines (and paper-style quoted task headers) name the task;
* a description wrapped onto the next line(s) inside a tuple is joined with a space; a
  malformed tuple line followed by a tuple that reads (the line written again) is skipped and
  recorded in :attr:`Reading.warnings`.

Printed programs (:func:`geomanip.program.text.print_program`) read back identically here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Literal

from geomanip.errors import ProgramError
from geomanip.program.build import Located, build_markdown, build_text
from geomanip.program.codeform import (
    code_lines,
    fences,
    has_code,
    read_code_program,
    split_lines,
)
from geomanip.program.ir import TaskProgram
from geomanip.program.lexer import Pos, TupleItem, lex
from geomanip.program.normalize import normalize_text

Layout = Literal["text", "markdown", "trailing-flows", "code", "json"]
LAYOUTS: tuple[Layout, ...] = ("text", "markdown", "trailing-flows", "code", "json")
"""Every layout :func:`read_answer` reports."""


@dataclass(frozen=True)
class Reading:
    """A program read from an answer, and the layout it was written in.

    Attributes:
        programs: the programs, in order (one per task header; exactly one for the JSON and
            code layouts).
        layout: one of :data:`LAYOUTS`.
    """

    programs: tuple[TaskProgram, ...]
    layout: Layout
    starts: tuple[Pos, ...] = field(default=(), compare=False, repr=False)
    """Where each program starts in the answer (line, column; 1-based)."""
    warnings: tuple[str, ...] = field(default=(), compare=False)
    """What was skipped to read the answer (a malformed tuple written again on the next line;
    a code flow function whose condition cannot be recovered)."""


def _with_task(prog: TaskProgram, task: str | None) -> TaskProgram:
    if not prog.task and task:
        return TaskProgram(normalize_text(task), prog.stages)
    return prog


def _json_candidates(lines: list[str]) -> list[tuple[int, str, bool]]:
    """(0-based first line, text, explicitly JSON) of every place a JSON program may be."""
    text = "\n".join(lines)
    out: list[tuple[int, str, bool]] = []
    stripped = text.strip()
    if stripped.startswith("{") and stripped.endswith("}"):
        first = next(i for i, line in enumerate(lines) if line.strip())
        out.append((first, stripped, True))
    for f in fences(lines):
        body = "\n".join(lines[k] for k in f.body).strip()
        if f.lang in ("json", "jsonc", "json5") or (not f.lang and body.startswith("{")):
            out.append((f.open + 1, body, f.lang.startswith("json")))
    return out


def _read_json(lines: list[str]) -> tuple[TaskProgram | None, ProgramError | None]:
    from geomanip.program.jsonform import program_from_json

    failure: ProgramError | None = None
    for first, body, explicit in _json_candidates(lines):
        try:
            data = json.loads(body)
        except json.JSONDecodeError as exc:
            if explicit and failure is None:
                failure = ProgramError(
                    f"the JSON in the answer does not decode: {exc.msg}",
                    first + exc.lineno,
                    exc.colno,
                    "one JSON object following the program schema",
                )
            continue
        if not (isinstance(data, dict) and "stages" in data):
            continue
        try:
            return program_from_json(data), None
        except ProgramError as exc:
            raise ProgramError(
                f"the JSON program is invalid: {exc}",
                first + 1,
                1,
                exc.expected or "a program following the schema",
            ) from None
    return None, failure


def _markdown(text: str, warnings: list[str] | None = None) -> list[Located]:
    return build_markdown(lex(text, markdown=True, warnings=warnings))


def _is_text_form(answer: str, programs: list[TaskProgram]) -> bool:
    try:
        return [p.program for p in build_text(lex(answer, markdown=False))] == programs
    except ProgramError:
        return False


def read_answer(answer: str, task: str | None = None) -> Reading:
    """Every program in ``answer`` and its layout (see the module docstring).

    Args:
        answer: the model's answer.
        task: the task text, used for programs that name none.

    Raises:
        ProgramError: nothing in the answer reads as a program, with the line, column and
            what was expected (a malformed tuple, a tuple before any stage header, no stages,
            a stage named that does not exist, two flows for one stage, …).
    """
    lines = split_lines(answer)
    json_program, json_failure = _read_json(lines)
    if json_program is not None:
        return Reading((_with_task(json_program, task),), "json", (Pos(1, 1),))
    try:
        return _read_tuples(answer, lines, task)
    except ProgramError:
        if json_failure is not None:
            raise json_failure from None
        raise


def _read_tuples(answer: str, lines: list[str], task: str | None) -> Reading:
    if has_code(lines):
        code = code_lines(lines)
        rest = "\n".join("" if k in code else line for k, line in enumerate(lines))
        plain = [it for it in lex(rest, markdown=True) if isinstance(it, TupleItem)]
        if not plain:
            notes: list[str] = []
            program = read_code_program(answer, task, notes)
            return Reading((program,), "code", (Pos(1, 1),), tuple(notes))
        answer = rest
    warnings: list[str] = []
    located = _markdown(answer, warnings)
    if not located:
        raise ProgramError("the answer contains no stages", 1, 1, "stage headers with tuples")
    programs = [_with_task(p.program, task) for p in located]
    if any(p.redirected for p in located):
        layout: Layout = "trailing-flows"
    elif _is_text_form(answer, [p.program for p in located]):
        layout = "text"
    else:
        layout = "markdown"
    return Reading(tuple(programs), layout, tuple(p.pos for p in located), tuple(warnings))


def extract_programs(answer: str) -> list[TaskProgram]:
    """Every program in an answer (one per task header), in order.

    Raises:
        ProgramError: as :func:`read_answer`.
    """
    return list(read_answer(answer).programs)


def extract_program(answer: str, task: str | None = None) -> TaskProgram:
    """The one program in a model answer, in any layout :func:`read_answer` recognises.

    Args:
        answer: the model's answer.
        task: the task text, used when the answer names none (default ``""``).

    Raises:
        ProgramError: as :func:`read_answer`, or several tasks in the answer.
    """
    reading = read_answer(answer, task)
    if len(reading.programs) > 1:
        second = reading.starts[1]
        raise ProgramError(
            f"the answer contains {len(reading.programs)} tasks; expected one "
            "(the second starts here)",
            second.line,
            second.column,
            "one task per answer",
        )
    return reading.programs[0]


def layout_of(answer: str) -> Layout:
    """Which layout :func:`read_answer` reads ``answer`` in (for the records).

    Raises:
        ProgramError: the answer does not read as a program.
    """
    return read_answer(answer).layout
