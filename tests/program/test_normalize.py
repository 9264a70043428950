"""Tests of string normalisation: idempotence and the documented transformations."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from geomanip.program import TaskProgram, normalize_program, normalize_segment, normalize_text
from tests.program.strategies import programs

_any = st.text(alphabet=st.characters(exclude_categories=["Cs"]), max_size=30)


@given(_any)
def test_normalize_text_is_idempotent(s: str) -> None:
    assert normalize_text(normalize_text(s)) == normalize_text(s)


@given(_any)
def test_normalize_segment_is_idempotent(s: str) -> None:
    assert normalize_segment(normalize_segment(s)) == normalize_segment(s)


def test_normalize_text_examples() -> None:
    assert normalize_text('  "The Center  of\n`A`"  ') == "the center of a"
    assert normalize_text('the "red" block') == 'the "red" block'
    assert normalize_text("`") == ""


def test_normalize_segment_examples() -> None:
    assert normalize_segment("The `Handle`") == "handle"
    assert normalize_segment('the the "cup"') == "cup"
    assert normalize_segment("a") == "a"  # an article alone is a name ("the center of A")
    assert normalize_segment("theatre") == "theatre"


@given(programs)
def test_normalize_program_fixes_normalised_programs(p: TaskProgram) -> None:
    assert normalize_program(p) == p
