"""The live program check: issues at their lines, all of them, fast, never raising."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from geomanip.agent.validate import validate_program
from geomanip.perception.selection import LabelSelector
from geomanip.program.text import parse_program, print_program

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = sorted((ROOT / "programs" / "metaworld").glob("*.txt")) + sorted(
    (ROOT / "programs" / "libero").rglob("*.txt"))
SHELF = (ROOT / "programs" / "metaworld" / "shelf-place.txt").read_text()
BASKETBALL = (ROOT / "programs" / "metaworld" / "basketball.txt").read_text()
UNREADABLE = "the center of the body of the blue cube is frobbed with the bottom"


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_library_programs_are_ok_with_no_issues() -> None:
    assert len(LIBRARY) > 20
    for path in LIBRARY:
        v = validate_program(path.read_text())
        assert v.ok, (path, v.issues)
        assert v.issues == (), (path, v.issues)
        assert v.program == parse_program(path.read_text())


def test_a_syntax_error_on_line_5_is_reported_on_line_5() -> None:
    lines = SHELF.splitlines()
    assert "stage: (stage 1)" in lines[4]
    lines[4] = '  - "grasp the blue cube stage: (stage 1)'  # an unbalanced quote
    v = validate_program("\n".join(lines))
    assert not v.ok and v.program is None
    assert v.issues and v.issues[0].line == 5


def test_an_unreadable_constraint_is_reported_at_its_line() -> None:
    text = SHELF.replace("is above the bottom of the middle stack of the shelf by 10 cm",
                         "is frobbed with the bottom")
    v = validate_program(text)
    assert not v.ok and v.program is not None
    assert [i.line for i in v.issues] == [_line_of(text, UNREADABLE)]
    assert "stage 2" in v.issues[0].message and "supported relations" in v.issues[0].message


def test_several_errors_are_all_reported() -> None:
    text = (SHELF.replace("is above the bottom of the middle stack of the shelf by 10 cm",
                          "is frobbed with the bottom")
            .replace('<"grasp", "the body of the blue cube">', '<"grsp" "the body of the blue cube">')
            .replace('<"release">', '<"release">\n    - <"flow constraints", "the moon is blue">'))
    v = validate_program(text)
    assert not v.ok
    lines = [i.line for i in v.issues]
    assert lines == sorted(lines)
    assert _line_of(text, '"grsp"') in lines  # syntax
    assert _line_of(text, UNREADABLE) in lines  # relation, found despite the syntax error
    assert _line_of(text, "the moon is blue") in lines  # undecidable flow condition
    assert len(v.issues) == 3


def test_two_syntax_errors_are_both_reported() -> None:
    lines = BASKETBALL.splitlines()
    lines[3] = lines[3].replace('<"grasp",', '<"grasp"')  # no comma
    lines[8] = lines[8].replace('<"sub-goal', '<sub-goal')  # no opening quote
    v = validate_program("\n".join(lines))
    assert [i.line for i in v.issues] == [4, 9]
    assert all(i.column > 0 for i in v.issues)


def test_an_unknown_flow_form_is_at_the_flow_line() -> None:
    text = BASKETBALL.replace('<"release">',
                              '<"release">\n    - <"flow constraints", "dance a jig"> (sing loudly)')
    v = validate_program(text)
    assert not v.ok
    assert [i.line for i in v.issues] == [_line_of(text, "dance a jig")]


def test_with_a_scene_every_part_must_resolve() -> None:
    scene = LabelSelector.for_metaworld("basketball")
    assert validate_program(BASKETBALL, scene=scene).issues == ()
    text = BASKETBALL.replace('"grasp", "the body of the basketball"', '"grasp", "the body of the banana"')
    v = validate_program(text, scene=scene)
    assert not v.ok
    (issue,) = v.issues
    assert issue.line == _line_of(text, "the body of the banana")
    assert "banana" in issue.message and "basketball" in issue.message  # the scene's objects listed


def test_a_ten_stage_program_is_checked_in_under_50_ms() -> None:
    p = parse_program(SHELF)
    ten = type(p)(p.task, (p.stages * 2)[:10])
    text = print_program(ten)
    validate_program(text)  # warm the imports
    t0 = time.perf_counter()
    for _ in range(5):
        v = validate_program(text)
    dt = (time.perf_counter() - t0) / 5
    assert v.ok and len(v.program.stages) == 10
    assert dt < 0.05, f"{dt * 1000:.1f} ms"


NASTY = [
    "", " ", "\n\n\n", "\x00\x01\x02\xff", "<", ">", '"', '<"', '<"grasp"', '- "a" stage:',
    '- "a" stage:\n  - <"grasp", "the handle of the teapot"', '<"flow constraints", "x">',
    "\ud7ff\ue000\uffff", "#" * 10_000, "- " * 50_000, '- "x":\n' * 3000, "\r\r\n\r",
    '- "s" stage:\n  - <"sub-goal constraints", "">', "\\" * 100, '"' * 101,
    '- "s" stage:\n  - <"path constraints", "the a of the b of the c", "is near">\n' * 200,
]


@pytest.mark.parametrize("text", NASTY)
def test_nasty_strings_never_raise(text: str) -> None:
    v = validate_program(text)
    assert isinstance(v.ok, bool)
    assert v.ok or v.issues
    assert all(i.line >= 0 and i.column >= 0 for i in v.issues)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=300),
                 st.lists(st.sampled_from(BASKETBALL.splitlines() + ["<", '"', ">", "", "-"]),
                          max_size=12).map("\n".join)))
def test_any_text_never_raises(text: str) -> None:
    v = validate_program(text)
    assert v.ok == (v.program is not None and not any(i.severity == "error" for i in v.issues))
    n = len(text.splitlines())
    assert all(0 <= i.line <= max(n, 1) for i in v.issues)
