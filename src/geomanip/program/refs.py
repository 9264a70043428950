"""Parsing references: "the center of the rim of the hoop" → ``GeometricRef``.

Grammar (after :func:`~geomanip.program.normalize.normalize_segment` of each segment)::

    ref      := segment ( "of" segment )*          split on the whole word "of"
    segment  := [article] words                    article ∈ {the, a, an}, dropped

Reading a :class:`GeometricRef` from the segments ``s1 … sn``:

* ``n ≥ 3``: geometry ``s1``, part ``s2 of … of s(n-1)``, object ``sn``
  ("the heading direction of the gripper approach of the robot").
* ``n = 2`` and ``s1`` is a geometry word (:func:`is_geometry_word`): part is
  :data:`~geomanip.program.ir.DEFAULT_PART` ("the center of the red block" →
  ``("center", "body", "red block")``) — unless ``s2`` contains `` the `` inside, which is the
  missing-"of" slip "the center of the body the drawer" → ``("center", "body", "drawer")``.
* ``n = 2`` otherwise: geometry is :data:`~geomanip.program.ir.DEFAULT_GEOMETRY`
  ("the surface of the table" → ``("area", "surface", "table")``).
* ``n = 1``: "the center B" (geometry word, then the object) → ``("center", "body", "b")``;
  a bare object "the teapot" → ``("area", "body", "teapot")``.

Reading a :class:`PartRef` (a grasp target): a leading geometry segment is dropped
("the area of the handle of the teapot" → ``("handle", "teapot")``); the last segment is the
object and the segments before it the part; one segment is the whole body
("the teapot" → ``("body", "teapot")``).

Every segment must hold a letter or a digit ("the center of the ???" is an error).
A reference is *canonical* when its printed text reads back as itself
(:func:`is_canonical_ref`); the printers only accept canonical references.
"""

from __future__ import annotations

import re

from geomanip.errors import ProgramError
from geomanip.program.ir import DEFAULT_GEOMETRY, DEFAULT_PART, GeometricRef, PartRef
from geomanip.program.normalize import normalize_segment

GEOMETRY_WORDS: frozenset[str] = frozenset(
    {
        "center", "centre", "axis", "heading direction", "heading", "direction", "normal",
        "binormal", "plane", "area", "point", "edge", "tip", "end", "corner", "line",
        "vector", "midpoint", "left edge", "right edge", "top edge", "bottom edge", "front edge", "back edge",
        "left point", "right point", "top point", "bottom point", "left area", "right area",
        "top area", "bottom area",
        # side surfaces (planes of a side's extreme layer) and world directions / planes
        "top surface", "bottom surface", "upper surface", "lower surface", "top face",
        "bottom face", "front face", "back face", "front surface", "back surface", "left face",
        "right face", "left surface", "right surface", "horizontal surface", "side surface",
    }
)  # fmt: skip
"""Whole segments that name a geometric primitive rather than a part."""

GEOMETRY_HEADS: frozenset[str] = frozenset(
    {
        "edge", "point", "area", "side", "axis", "center", "centre", "normal", "binormal",
        "plane", "direction", "tip", "end", "corner", "line", "vector", "midpoint",
    }
)  # fmt: skip
"""Last words that make any segment a geometry word: "X edge", "X point", "X side", …"""

REF_FORM = 'the <geometry> of the <part> of the <object>, e.g. "the center of the rim of the hoop"'
PART_FORM = 'the <part> of the <object>, e.g. "the handle of the teapot"'

_OF = re.compile(r"\bof\b")
_INNER_THE = " the "


def is_geometry_word(segment: str) -> bool:
    """True when ``segment`` (normalised) names a geometric primitive, not a part."""
    if segment in GEOMETRY_WORDS:
        return True
    words = segment.split(" ")
    return len(words) > 0 and words[-1] in GEOMETRY_HEADS


def _segments(text: str, form: str) -> list[str]:
    raw = normalize_segment(text)
    if not raw:
        raise ProgramError(f"the reference {text!r} is empty", expected=form)
    if raw in ("the", "an"):  # a lone "a" is a name, as in "the center of A"
        raise ProgramError(f"the reference {text!r} is only an article", expected=form)
    pieces = _OF.split(raw)
    segments = [normalize_segment(p) for p in pieces]
    for i, seg in enumerate(segments):
        where = "first" if i == 0 else "last" if i == len(segments) - 1 else f"#{i + 1}"
        if not seg:
            raise ProgramError(
                f"the reference {text!r} has an empty {where} segment around 'of'", expected=form
            )
        if not any(c.isalnum() for c in seg):
            raise ProgramError(
                f"the {where} segment {seg!r} of the reference {text!r} has no letter or digit",
                expected=form,
            )
    return segments


def parse_ref(text: str) -> GeometricRef:
    """Read a geometric reference; see the module docstring for the rules.

    Raises:
        ProgramError: empty text, an empty segment ("the center of of the cup"), or a lone
            geometry word with no object ("the center").
    """
    segs = _segments(text, REF_FORM)
    if len(segs) >= 3:
        return GeometricRef(segs[0], " of ".join(segs[1:-1]), segs[-1])
    if len(segs) == 2:
        first, second = segs
        if is_geometry_word(first):
            if _INNER_THE in second:
                part, obj = second.split(_INNER_THE, 1)
                part, obj = normalize_segment(part), normalize_segment(obj)
                if part and obj:
                    return GeometricRef(first, part, obj)
            return GeometricRef(first, DEFAULT_PART, second)
        return GeometricRef(DEFAULT_GEOMETRY, first, second)
    (only,) = segs
    if is_geometry_word(only):
        raise ProgramError(
            f"the reference {text!r} names a geometry but no object", expected=REF_FORM
        )
    words = only.split(" ")
    for k in range(len(words) - 1, 0, -1):
        head = " ".join(words[:k])
        if head in GEOMETRY_WORDS:
            return GeometricRef(head, DEFAULT_PART, " ".join(words[k:]))
    return GeometricRef(DEFAULT_GEOMETRY, DEFAULT_PART, only)


def parse_part(text: str) -> PartRef:
    """Read a part reference (a grasp target); see the module docstring for the rules.

    Raises:
        ProgramError: empty text or an empty segment.
    """
    segs = _segments(text, PART_FORM)
    if len(segs) >= 2 and is_geometry_word(segs[0]):
        segs = segs[1:]
    if len(segs) == 1:
        if is_geometry_word(segs[0]):
            raise ProgramError(f"the part {text!r} names no object", expected=PART_FORM)
        return PartRef(DEFAULT_PART, segs[0])
    return PartRef(" of ".join(segs[:-1]), segs[-1])


def is_canonical_ref(ref: GeometricRef) -> bool:
    """True when ``ref.text`` reads back as ``ref`` (required by the printers)."""
    try:
        return parse_ref(ref.text) == ref
    except ProgramError:
        return False


def is_canonical_part(part: PartRef) -> bool:
    """True when ``part.key`` reads back as ``part`` (required by the printers)."""
    try:
        return parse_part(part.key) == part
    except ProgramError:
        return False
