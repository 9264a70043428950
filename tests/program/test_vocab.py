"""Tests of the tuple-type vocabulary and its edit-distance typo tolerance."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from geomanip.program.vocab import TUPLE_TYPES, TupleType, edit_distance, resolve_tuple_type


@pytest.mark.parametrize(
    ("written", "expected"),
    [
        ("sub-goal constraints", TupleType.SUBGOAL),
        ("sub-goal constaints", TupleType.SUBGOAL),
        ("Sub-Goal  Constraint", TupleType.SUBGOAL),
        ("sub goal constraints", TupleType.SUBGOAL),
        ("subgoal constraint", TupleType.SUBGOAL),
        ("sub-goal constarints", TupleType.SUBGOAL),  # a swap is one edit
        ("path constaints", TupleType.PATH),
        ("path constraint", TupleType.PATH),
        ("flow constraint", TupleType.FLOW),
        ("grasp", TupleType.GRASP),
        ("grap", TupleType.GRASP),
        ("release", TupleType.RELEASE),
        ("relase", TupleType.RELEASE),
    ],
)
def test_typos_within_tolerance_resolve(written: str, expected: TupleType) -> None:
    assert resolve_tuple_type(written) is expected


@pytest.mark.parametrize(
    "written",
    ["sub-goal contraptions", "constraints", "goal", "grab it", "relax", "", "path", "flow"],
)
def test_far_words_are_rejected(written: str) -> None:
    assert resolve_tuple_type(written) is None


def test_every_vocabulary_entry_resolves_to_itself() -> None:
    for word, kind in TUPLE_TYPES.items():
        assert resolve_tuple_type(word) is kind


_short = st.text(alphabet="abcs-", max_size=6)


@given(_short, _short)
def test_edit_distance_is_symmetric_and_zero_only_on_equality(a: str, b: str) -> None:
    assert edit_distance(a, b) == edit_distance(b, a)
    assert (edit_distance(a, b) == 0) == (a == b)
    assert edit_distance(a, b) <= max(len(a), len(b))


def test_edit_distance_counts_swaps_once() -> None:
    assert edit_distance("ab", "ba") == 1
    assert edit_distance("kitten", "sitting") == 3
