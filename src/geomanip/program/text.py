"""The paper's text form of a constraint program: parser and printer.

Grammar (text mode; the lexical rules are in :mod:`geomanip.program.lexer`, the structural
rules in :mod:`geomanip.program.build`)::

    input    := ( task | stage | prose | comment | blank )*
    task     := bullet? quoted-name ":"?                      followed by deeper stages
    stage    := bullet? quoted-name ["stage"] [":"] ["(stage" N ")"] [":"]
                ( tuple-line )+                                   the stage's tuples
    tuple-line := anything? tuple ( sep tuple )* note?
    tuple    := "<" string ( "," string )* [","] ">"
    note     := "(" text ")" | text                           a remark after the tuple
    comment  := "#" text

Example (the paper's appendix)::

    - "pouring liquid from teapot until the cup is filled":
      - "grasp teapot" stage: (stage 1)
        - <"grasp", "the handle of the teapot">
        - <"sub-goal constraints", "the heading direction of the gripper approach of the robot",
           "the plane of the surface of the table", "… is parallel to …">
      - "tilt teapot until the cup is filled with water" stage: (stage 3)
        - <"flow constraints", "the cup is filled with water"> (go to stage 3 if satisfied; …)

Tuple types are matched with typo tolerance (:mod:`geomanip.program.vocab`); references are
read by :func:`geomanip.program.refs.parse_ref`; every string is normalised
(:mod:`geomanip.program.normalize`). Prose lines are allowed outside stages (they close the
open stage) and rejected inside a stage; Markdown answers go through
:func:`geomanip.program.markdown.extract_program` instead, which ignores prose anywhere.

Canonical printing (:func:`print_program`): the task header ``- "task":`` (omitted when the
task is empty), then per stage ``- "name" stage: (stage N)`` indented two spaces under the
task, and its tuples two spaces deeper, in the order grasp/release, sub-goal constraints,
path constraints, flow constraint; a note follows its tuple as `` (note)``. Escaping: inside
the double quotes a backslash is written ``\\\\`` and a double quote ``\\"``; nothing else is
escaped (normalised strings hold no newlines). ``parse_program(print_program(p)) ==
normalize_program(p)`` for every valid ``p``.
"""

from __future__ import annotations

from geomanip.errors import ProgramError
from geomanip.program.build import build_text
from geomanip.program.ir import Constraint, Stage, StageKind, TaskProgram
from geomanip.program.lexer import escape, lex
from geomanip.program.normalize import normalize_text
from geomanip.program.validate import validate_program

INDENT = "  "


def parse_programs(text: str) -> list[TaskProgram]:
    """Every task in ``text`` (one program per task header; headerless stages form one
    program with task ``""``), in order.

    Raises:
        ProgramError: malformed input, with the 1-based line and column and what was
            expected there.
    """
    return [located.program for located in build_text(lex(text, markdown=False))]


def parse_program(text: str, task: str | None = None) -> TaskProgram:
    """The single program in ``text``.

    Args:
        text: the program in the paper's text form.
        task: the task text to use when ``text`` has no task header (default ``""``).

    Raises:
        ProgramError: malformed input, or more than one task in ``text``.
    """
    located = build_text(lex(text, markdown=False))
    if len(located) != 1:
        second = located[1].pos
        raise ProgramError(
            f"expected exactly one task, found {len(located)}; the second starts here",
            second.line,
            second.column,
            "one task (use parse_programs for several)",
        )
    prog = located[0].program
    if not prog.task and task:
        prog = TaskProgram(normalize_text(task), prog.stages)
    return prog


def _q(text: str) -> str:
    return f'"{escape(text)}"'


def _constraint_line(word: str, c: Constraint) -> str:
    parts = [_q(word), *(_q(r.text) for r in c.refs), _q(c.description)]
    note = f" ({c.note})" if c.note else ""
    return f"<{', '.join(parts)}>{note}"


def print_program(program: TaskProgram) -> str:
    """The canonical text form of ``program`` (see the module docstring).

    Raises:
        ProgramError: ``program`` is not valid (:func:`~geomanip.program.validate.validate_program`).
    """
    validate_program(program)
    lines: list[str] = []
    base = ""
    if program.task:
        lines.append(f"- {_q(program.task)}:")
        base = INDENT
    for number, st in enumerate(program.stages, start=1):
        lines.append(f"{base}- {_q(st.name)} stage: (stage {number})")
        pre = f"{base}{INDENT}- "
        lines.extend(pre + t for t in stage_tuple_lines(st))
    return "\n".join(lines) + "\n"


def stage_tuple_lines(st: Stage, with_flow: bool = True) -> list[str]:
    """The canonical tuple lines of one stage (no bullet, no indent), in printing order:
    grasp/release, sub-goal constraints, path constraints, then the flow constraint."""
    lines: list[str] = []
    if st.kind is StageKind.GRASP:
        target = "" if st.grasp_target is None else st.grasp_target.key
        lines.append(f'<"grasp", {_q(target)}>')
    elif st.kind is StageKind.RELEASE:
        lines.append('<"release">')
    lines.extend(_constraint_line("sub-goal constraints", c) for c in st.subgoals)
    lines.extend(_constraint_line("path constraints", c) for c in st.paths)
    if with_flow and st.flow is not None:
        note = f" ({st.flow.note})" if st.flow.note else ""
        lines.append(f'<"flow constraints", {_q(st.flow.condition)}>{note}')
    return lines


def print_programs(programs: list[TaskProgram]) -> str:
    """Several programs, one after another (each must have a non-empty task to read back as
    separate programs)."""
    return "".join(print_program(p) for p in programs)
