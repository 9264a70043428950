"""Layout slips models make: a description wrapped onto the next line inside its tuple, a
tuple line broken and then written again, a bold numbered stage header with a stage marker,
and a heading that only groups the stage items. Each reads back the program as printed; a
really malformed answer is still a ProgramError with its position."""

from __future__ import annotations

import dataclasses
import re

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from geomanip.errors import ProgramError
from geomanip.program import StageKind, TaskProgram, print_program
from geomanip.program.lexer import escape
from geomanip.program.markdown import read_answer
from geomanip.program.text import stage_tuple_lines
from tests.program.strategies import programs

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
_TUPLE_START = re.compile(r"<\s*[\"'“‘]")
_QUOTES = "\"'“”‘’\\"


def _wrap_points(line: str) -> list[int]:
    """Spaces inside the last string of a sub-goal or path constraint line without a note,
    where it can be wrapped."""
    if not line.endswith('">') or not re.search(r'<"(?:sub-goal|path) constraints", ', line):
        return []
    end = len(line) - 2
    start = line.rfind(', "', 0, end) + 3
    if start < 3:
        return []
    out = []
    for k in range(start + 1, end - 1):
        if line[k] != " " or line[k - 1] in _QUOTES + " " or line[k + 1] == " ":
            continue
        rest = line[k + 1:].strip()
        if rest and not _TUPLE_START.search(rest) and not rest.startswith(("```", "~~~")):
            out.append(k)
    return out


@SETTINGS
@given(programs, st.data())
def test_a_description_wrapped_onto_the_next_line_reads_back(p: TaskProgram, data: st.DataObject) -> None:
    """Wrapping one description at a space (continuation indented) changes nothing read."""
    lines = print_program(p).split("\n")
    cands = [(i, k) for i, line in enumerate(lines) for k in _wrap_points(line)]
    assume(cands)
    i, k = data.draw(st.sampled_from(cands))
    wrapped = [*lines[:i], lines[i][:k], "      " + lines[i][k + 1:], *lines[i + 1:]]
    reading = read_answer("\n".join(wrapped))
    assert reading.programs == (p,)
    assert reading.warnings == ()


@SETTINGS
@given(programs, st.data())
def test_a_broken_tuple_line_written_again_is_skipped_with_a_warning(p: TaskProgram, data: st.DataObject) -> None:
    """A truncated copy of a tuple line just above it is skipped and recorded, nothing else."""
    lines = print_program(p).split("\n")
    tuple_lines = [i for i, line in enumerate(lines) if '<"' in line and line.endswith('">')]
    assume(tuple_lines)
    i = data.draw(st.sampled_from(tuple_lines))
    line = lines[i]
    first = line.index('<"') + 3
    cut = data.draw(st.integers(first, len(line) - 2))
    broken = line[:cut].rstrip()
    assume(not broken.endswith(('"', "'", "”", "’", ",")))
    answer = "\n".join([*lines[:i], broken, *lines[i:]])
    reading = read_answer(answer)
    assert reading.programs == (p,)
    assert len(reading.warnings) == 1 and f"line {i + 1}:" in reading.warnings[0]


def test_a_broken_tuple_not_written_again_is_still_an_error_with_its_position() -> None:
    answer = '## Stage 1: grasp\n- <"grasp", "the lid of the jar\n\nThe jar is then opened.\n'
    with pytest.raises(ProgramError) as info:
        read_answer(answer)
    assert info.value.line == 2 and "unterminated" in str(info.value)


def test_a_wrap_stops_at_a_line_that_starts_a_tuple() -> None:
    """The next tuple is never swallowed into a string left open."""
    answer = ('## Stage 1: lift\n- <"sub-goal constraints", "the center of the body of the jar", '
              '"the center of the body of the jar is above its initial position by\n'
              '- <"sub-goal constraints", "the center of the body of the jar", '
              '"the center of the body of the jar is above its initial position by 5 cm">\n')
    reading = read_answer(answer)
    (stage,) = reading.programs[0].stages
    assert [c.description for c in stage.subgoals] == [
        "the center of the body of the jar is above its initial position by 5 cm"]
    assert len(reading.warnings) == 1


def _grouped(p: TaskProgram, heading: str, bold_number: bool) -> str:
    out = ["Here is my plan.", "", heading]
    for n, s in enumerate(p.stages, start=1):
        label = {StageKind.GRASP: "Grasp", StageKind.RELEASE: "Release"}.get(s.kind, "Move")
        if bold_number:
            out.append(f"**{n}. {escape(s.name)}** (stage {n})")
        else:
            out.append(f'{n}. **{label}** — "{escape(s.name)}"')
        out += [f"   - {t}" for t in stage_tuple_lines(s)]
    return "\n".join(out) + "\n"


_NAMES = ["grasp the jar's lid", "lift the lid", "turn the cap of the jar", "let go", "move over the bowl",
          "push the drawer's knob", "open it"]


def _named(p: TaskProgram, data: st.DataObject) -> TaskProgram:
    names = data.draw(st.lists(st.sampled_from(_NAMES), min_size=len(p.stages), max_size=len(p.stages)))
    stages = tuple(dataclasses.replace(s, name=n) for s, n in zip(p.stages, names, strict=True))
    return dataclasses.replace(p, task="", stages=stages)


@SETTINGS
@given(programs.filter(lambda p: len(p.stages) >= 2), st.data(),
       st.sampled_from(["## Stages", "### Steps:", "**Plan**", "## The stages"]))
def test_a_heading_that_only_groups_the_stage_items_is_not_a_stage(p: TaskProgram, data: st.DataObject,
                                                                   heading: str) -> None:
    """'## Stages' over '1. **Grasp** — "name"' items: the items are the stages."""
    p = _named(p, data)
    assert read_answer(_grouped(p, heading, bold_number=False)).programs == (p,)


@SETTINGS
@given(programs, st.data())
def test_bold_numbered_headers_with_a_stage_marker_are_stages(p: TaskProgram, data: st.DataObject) -> None:
    """'**1. Grasp the jar's lid** (stage 1)', apostrophes included."""
    p = _named(p, data)
    assert read_answer(_grouped(p, "", bold_number=True)).programs == (p,)


def test_a_heading_over_a_single_stage_item_still_names_nothing_new() -> None:
    """A grouping word over one item is not demoted: that heading may well be the stage."""
    answer = '## Plan\n- <"grasp", "the lid of the jar">\n'
    (prog,) = read_answer(answer).programs
    assert [s.name for s in prog.stages] == ["plan"]
