"""Reading the constraint program out of a Markdown-wrapped model answer.

Model answers put the paper's tuples inside Markdown: a heading per stage
("#### Stage 2: Align the ring with the stick"), **bold** stage names, bullets (``-``, ``*``,
``1.``), code fences, prose before, between and after the tuples, and remarks after the flow
constraint ("(go to stage 3 if satisfied; repeat stage 2 if not)"). The extractor keeps the
tuples and the headers that own them and ignores the rest:

* code-fence lines (```` ``` ````, ``~~~``) are dropped, their contents read like any line;
* every tuple ``<"…", …>`` anywhere on a line is read by the same lexer as the text form
  (:mod:`geomanip.program.lexer`), so a malformed tuple is still an error with its position;
* headers are ranked (list item < bold line < ``#`` heading < quoted name < explicit
  "Stage N" marker); the highest rank that owns tuples defines the stages
  (:func:`geomanip.program.build.build_markdown`); weaker headers, section labels such as
  "**Sub-goal constraints:**" and all prose are ignored;
* "Task: …" lines (and paper-style quoted task headers) name the task.

Printed programs (:func:`geomanip.program.text.print_program`) read back identically here.
"""

from __future__ import annotations

from geomanip.errors import ProgramError
from geomanip.program.build import build_markdown
from geomanip.program.ir import TaskProgram
from geomanip.program.lexer import lex
from geomanip.program.normalize import normalize_text


def extract_programs(answer: str) -> list[TaskProgram]:
    """Every program in a Markdown answer (one per task header), in order.

    Raises:
        ProgramError: a malformed tuple, a tuple before any stage header, or no stages.
    """
    return [located.program for located in build_markdown(lex(answer, markdown=True))]


def extract_program(answer: str, task: str | None = None) -> TaskProgram:
    """The one program in a Markdown answer.

    Args:
        answer: the model's answer.
        task: the task text, used when the answer names none (default ``""``).

    Raises:
        ProgramError: a malformed tuple, no stages, or several tasks in the answer.
    """
    located = build_markdown(lex(answer, markdown=True))
    if not located:
        raise ProgramError("the answer contains no stages", 1, 1, "stage headers with tuples")
    if len(located) > 1:
        second = located[1].pos
        raise ProgramError(
            f"the answer contains {len(located)} tasks; expected one (the second starts here)",
            second.line,
            second.column,
            "one task per answer",
        )
    prog = located[0].program
    if not prog.task and task:
        prog = TaskProgram(normalize_text(task), prog.stages)
    return prog
