"""Any input either parses or raises ProgramError with a real position; nothing else escapes."""

from __future__ import annotations

from collections.abc import Callable

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geomanip.errors import ProgramError
from geomanip.program import TaskProgram, extract_programs, parse_programs, print_program
from tests.program.strategies import programs

_pieces = st.sampled_from(
    ['<"', '">', '", "', "<", ">", '"', "'", "\n", "  ", "- ", "### Stage 1: ", "**", "`",
     "```\n", "grasp", "release", "sub-goal constraints", "flow constraints", " of the ",
     "stage:", "(stage 2)", "(", ")", "\\", ",", "task: ", "#", "é", "\t"]
)  # fmt: skip
_soup = st.lists(st.one_of(_pieces, st.text(max_size=3)), max_size=40).map("".join)

Parser = Callable[[str], list[TaskProgram]]


def _check(parse: Parser, text: str) -> None:
    try:
        parse(text)
    except ProgramError as exc:
        n_lines = text.replace("\r\n", "\n").replace("\r", "\n").count("\n") + 1
        assert 1 <= exc.line <= n_lines, (exc.line, n_lines)
        assert exc.column >= 1
        assert exc.expected


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_soup)
def test_token_soup_only_raises_program_error(text: str) -> None:
    _check(parse_programs, text)
    _check(extract_programs, text)


@st.composite
def _mutated(draw: st.DrawFn) -> str:
    text = print_program(draw(programs))
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(text)))
        j = draw(st.integers(i, min(len(text), i + 4)))
        text = text[:i] + draw(st.sampled_from(["", '"', "<", ">", ",", "\n", "x"])) + text[j:]
    return text


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutated())
def test_mutated_printed_programs_only_raise_program_error(text: str) -> None:
    _check(parse_programs, text)
    _check(extract_programs, text)


def test_long_lines_full_of_quotes_are_fast() -> None:
    line = '- "' + '" x "' * 20000 + "\n"
    _check(parse_programs, line)
    _check(extract_programs, line)
