"""Normalisation of the strings a constraint program carries.

Two spellings of one program must compare equal, so every string that enters the IR goes
through one of two functions here:

* :func:`normalize_text` — for task text, stage names, constraint descriptions, notes and flow
  conditions: backticks removed, lower case, runs of whitespace (any Unicode whitespace,
  newlines included) collapsed to one space, quote characters stripped from both ends.
* :func:`normalize_segment` — for one segment of a reference ("the heading direction" of
  "the heading direction of the gripper approach of the robot"): as above, and in addition
  every double-quote character and ``*`` is removed (references never contain them) and
  leading articles ("the", "a", "an") are stripped.

Both are idempotent: ``f(f(s)) == f(s)``. :func:`normalize_program` applies them to a whole
:class:`~geomanip.program.ir.TaskProgram`; the parsers return normalised programs, and
``parse(print(p)) == normalize_program(p)`` for every valid program ``p``.
"""

from __future__ import annotations

import re

from geomanip.program.ir import (
    Constraint,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    TaskProgram,
)

BOUNDARY_QUOTES = "\"'“”‘’„«»"
"""Characters stripped from both ends of every normalised string."""

_REF_DROPPED = str.maketrans("", "", '`"“”„«»*')
_ARTICLES = re.compile(r"^(?:(?:the|a|an)\s+)+")


def collapse_spaces(text: str) -> str:
    """Runs of whitespace (any Unicode whitespace) → one space; no leading/trailing space."""
    return " ".join(text.split())


def _strip_boundary(text: str) -> str:
    prev = None
    while prev != text:
        prev = text
        text = text.strip().strip(BOUNDARY_QUOTES).strip()
    return text


def normalize_text(text: str) -> str:
    """Normalise free text (descriptions, names, notes, conditions).

    Backticks are dropped (language models sprinkle them around references), the text is
    lower-cased, whitespace collapsed, and quote characters stripped from both ends.
    Interior quotes survive: ``'the "red" block'`` stays ``the "red" block``.
    """
    return _strip_boundary(collapse_spaces(text.replace("`", "").lower()))


def normalize_segment(text: str) -> str:
    """Normalise one segment of a reference: :func:`normalize_text`, minus quotes and articles.

    ``'The `Handle`'`` → ``"handle"``; ``"the the cup"`` → ``"cup"``. An article is only
    stripped when a word follows it, so the object "A" of "the center of A" stays ``"a"``.
    """
    text = collapse_spaces(text.translate(_REF_DROPPED).lower())
    prev = None
    while prev != text:
        prev = text
        text = _strip_boundary(text)
        text = _ARTICLES.sub("", text)
    return text


def normalize_ref(ref: GeometricRef) -> GeometricRef:
    """Every field through :func:`normalize_segment`."""
    return GeometricRef(
        normalize_segment(ref.geometry), normalize_segment(ref.part), normalize_segment(ref.obj)
    )


def normalize_part(part: PartRef) -> PartRef:
    """Every field through :func:`normalize_segment`."""
    return PartRef(normalize_segment(part.part), normalize_segment(part.obj))


def normalize_note(note: str | None) -> str | None:
    """:func:`normalize_text`, with an empty note becoming ``None``."""
    if note is None:
        return None
    text = normalize_text(note)
    return text or None


def _constraint(c: Constraint) -> Constraint:
    return Constraint(
        kind=c.kind,
        refs=tuple(normalize_ref(r) for r in c.refs),
        description=normalize_text(c.description),
        note=normalize_note(c.note),
    )


def normalize_stage(stage: Stage) -> Stage:
    """Every string of the stage normalised; structure unchanged."""
    flow = stage.flow
    return Stage(
        name=normalize_text(stage.name),
        kind=stage.kind,
        grasp_target=None if stage.grasp_target is None else normalize_part(stage.grasp_target),
        subgoals=tuple(_constraint(c) for c in stage.subgoals),
        paths=tuple(_constraint(c) for c in stage.paths),
        flow=None
        if flow is None
        else FlowConstraint(normalize_text(flow.condition), normalize_note(flow.note)),
    )


def normalize_program(program: TaskProgram) -> TaskProgram:
    """Every string of the program normalised; structure unchanged."""
    return TaskProgram(
        task=normalize_text(program.task),
        stages=tuple(normalize_stage(s) for s in program.stages),
    )
