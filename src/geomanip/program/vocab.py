"""The tuple-type vocabulary and its typo tolerance.

The first string of a tuple names its type. Language models misspell it ("sub-goal
constaints", "flow constraint", "path constarints"), so a written type is matched against
:data:`TUPLE_TYPES` by optimal-string-alignment distance (Levenshtein plus adjacent
transpositions) after lower-casing and collapsing whitespace. The tolerance is one edit for
words of up to 7 characters ("grasp", "release") and two edits for longer ones; a written type
is accepted when it is within tolerance of some vocabulary entry and every entry at the
smallest distance means the same type. Nothing else is special-cased.
"""

from __future__ import annotations

import enum

from geomanip.program.normalize import collapse_spaces


class TupleType(enum.Enum):
    """What a tuple is."""

    SUBGOAL = "sub-goal constraints"
    PATH = "path constraints"
    FLOW = "flow constraints"
    GRASP = "grasp"
    RELEASE = "release"


TUPLE_TYPES: dict[str, TupleType] = {
    "sub-goal constraints": TupleType.SUBGOAL,
    "subgoal constraints": TupleType.SUBGOAL,
    "path constraints": TupleType.PATH,
    "flow constraints": TupleType.FLOW,
    "grasp": TupleType.GRASP,
    "release": TupleType.RELEASE,
}
"""Every accepted spelling (before typo tolerance) and the type it means."""

VALID_TYPES_TEXT = ", ".join(f'"{w}"' for w in TUPLE_TYPES)


def edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions, swaps."""
    if a == b:
        return 0
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i in range(1, len(a) + 1):
        cur = [i] + [0] * len(b)
        for j in range(1, len(b) + 1):
            cost = 0 if a[i - 1] == b[j - 1] else 1
            cur[j] = min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                cur[j] = min(cur[j], prev2[j - 2] + 1)
        prev2, prev = prev, cur
    return prev[len(b)]


def tolerance(word: str) -> int:
    """Edits allowed against vocabulary entry ``word``: 1 up to 7 characters, else 2."""
    return 1 if len(word) <= 7 else 2


def resolve_tuple_type(written: str) -> TupleType | None:
    """The tuple type ``written`` means, or ``None`` when it is no (unambiguous) near match."""
    text = collapse_spaces(written.replace("`", "").lower()).strip("\"' ")
    exact = TUPLE_TYPES.get(text)
    if exact is not None:  # distance 0 is the unique best: no edit distances needed
        return exact
    scored = [(edit_distance(text, w), w) for w in TUPLE_TYPES]
    within = [(d, w) for d, w in scored if d <= tolerance(w)]
    if not within:
        return None
    best = min(d for d, _ in within)
    meanings = {TUPLE_TYPES[w] for d, w in within if d == best}
    return meanings.pop() if len(meanings) == 1 else None
