"""Hypothesis strategies for random *normalised, valid* constraint programs.

Free text (descriptions, names, notes, conditions) is drawn from almost all of Unicode —
quotes, backslashes, parentheses, angle brackets, commas, newlines, the word "of" — and then
normalised, so it lies in the space the parsers return. Reference segments are words that
cannot change how a reference splits: no whitespace or quote characters, never the words
"of", "the", "a", "an", and a part never starts with a geometry word.
"""

from __future__ import annotations

import re

from hypothesis import strategies as st

from geomanip.program.ir import (
    Constraint,
    ConstraintKind,
    FlowConstraint,
    GeometricRef,
    PartRef,
    Stage,
    StageKind,
    TaskProgram,
)
from geomanip.program.normalize import normalize_segment, normalize_text
from geomanip.program.refs import GEOMETRY_HEADS, GEOMETRY_WORDS

_AWKWARD = [*"\"'`\\<>(),;:*_#-“”‘’ \n\tabc", " of ", " the ", "stage", '", ', '">']
free_text = (
    st.lists(
        st.one_of(
            st.sampled_from(_AWKWARD),
            st.sampled_from(_AWKWARD),
            st.characters(exclude_categories=["Cs"]),
        ),
        max_size=30,
    )
    .map("".join)
    .map(normalize_text)
    .filter(bool)
)
"""Non-empty normalised free text."""

_RESERVED = {"of", "the", "a", "an"}
_GEOMETRYISH = set(GEOMETRY_HEADS) | {w for g in GEOMETRY_WORDS for w in g.split()}
_word_chars = st.one_of(
    st.characters(categories=("Ll", "Lu", "Lo", "Nd")),
    st.sampled_from(list("-_()<>,;:!?/.&\\'")),
)
word = (
    st.text(alphabet=_word_chars, min_size=1, max_size=8)
    .map(str.lower)
    .filter(lambda w: normalize_segment(w) == w and w not in _RESERVED)
    .filter(lambda w: not re.search(r"\bof\b", w) and not w.startswith(("'", "‘", "’")))
    .filter(lambda w: not w.endswith(("'", "‘", "’")))
)
alnum_word = word.filter(lambda w: any(c.isalnum() for c in w))
"""One word of a reference segment."""

segment = st.tuples(alnum_word, st.lists(word, max_size=2)).map(lambda t: " ".join([t[0], *t[1]]))
_part_word = word.filter(lambda w: w not in _GEOMETRYISH)
part_segment = st.tuples(
    _part_word.filter(lambda w: any(c.isalnum() for c in w)), st.lists(_part_word, max_size=2)
).map(lambda t: " ".join([t[0], *t[1]]))
part_name = st.lists(part_segment, min_size=1, max_size=2).map(" of ".join)

geometric_refs = st.builds(GeometricRef, segment, part_name, segment)
part_refs = st.builds(PartRef, part_name, segment)
notes = st.one_of(st.none(), free_text)


def constraints(kind: ConstraintKind) -> st.SearchStrategy[Constraint]:
    return st.builds(
        Constraint,
        st.just(kind),
        st.lists(geometric_refs, max_size=3).map(tuple),
        free_text,
        notes,
    )


flows = st.builds(FlowConstraint, free_text, notes)


@st.composite
def stages(draw: st.DrawFn) -> Stage:
    kind = draw(st.sampled_from(list(StageKind)))
    subgoals = tuple(draw(st.lists(constraints(ConstraintKind.SUBGOAL), max_size=3)))
    paths = tuple(draw(st.lists(constraints(ConstraintKind.PATH), max_size=2)))
    flow = draw(st.one_of(st.none(), flows))
    if kind is StageKind.MOVE and not (subgoals or paths or flow):
        flow = draw(flows)
    target = draw(st.one_of(st.none(), part_refs)) if kind is StageKind.GRASP else None
    name = draw(st.one_of(st.just(""), free_text))
    return Stage(name, kind, target, subgoals, paths, flow)


programs = st.builds(
    TaskProgram,
    st.one_of(st.just(""), free_text),
    st.lists(stages(), min_size=1, max_size=4).map(tuple),
)
"""Valid, normalised programs."""
