"""Constraint description → typed relation (:mod:`geomanip.constraints.relation_types`).

The parser reads one description in four steps:

1. **normalise**: lower case, single spaces, no trailing full stop; "remains / stays / keeps"
   become "is" and mark the relation as a path form (:class:`Remains`).
2. **family**: the first matching keyword family, in this order — distance ("the distance
   between"), return ("returns to its initial position", "moves back to where it started",
   "is at its initial position"), clearance ("avoids collision with", "does not touch", "is
   clear of", "a safe distance from"), rotate, orbit, press ("presses / pushes B by d", "B is
   pressed by d"), approach ("approaches B" = moves towards B), put-into ("put A into B"),
   move (towards / away / backwards / up / down …, and raised / lifted / lowered = up /
   down), level ("level with", "flush with", "at the same height as"), centred ("centered
   on"), colinear (also "aligned with", "points toward", "faces"), parallel / perpendicular /
   vertical / horizontal, contact ("in contact with", "touches", "rests on", "is on"),
   positional (above, below, over, under, higher / lower than, to the left / right of, in
   front of, behind; "at a height of d above"), "A is d from B", near ("near", "close to",
   "next to", "around", "within d of"), inside ("inside", "within", "in", "into",
   "enters"), intersect, reach (reaches, coincides with, is at, "in the middle of").
3. **quantity**: the first number with a unit is cut out of the text
   (:mod:`geomanip.constraints.units`): a length for positional, distance, colinear and move
   relations, an angle for rotate and orbit. A zero length ("around B by 0 cm", "is at B by
   0 cm") makes a near / reach relation a :class:`Coincide`.
4. **references**: the text around the keyword is split into the subject and the other
   reference(s), each read with :func:`geomanip.program.refs.parse_ref` ("its hinge" is "the
   hinge of" the subject's object; "its initial position" is the subject at the stage start).

Each reference read from the words is then **matched to the tuple's references** (the
constraint's ``refs``), because descriptions are sloppy: a tuple reference with the same part
and object wins (the description's geometry word is kept when it is a known one — "parallel to
the normal of the surface" with the tuple's "the plane of the surface" — else the tuple's);
failing that, one whose part is named anywhere in the words ("the hinge of the body of the
door" → "the axis of the hinge of the door"), or one with the same part; failing that, the one
whose part and object names share the most words with the reference's ("the center of the
button" → "the center of the body of the red button"; "the red button" → "the red button of
the button"), unless the two name different colours. An unmatched reference is kept as
written. A missing subject ("orbit the center of B by 30 degrees") is the
first tuple reference the words do not name, else the gripper centre.

**Definitions** of the wider forms (costs in :mod:`geomanip.constraints.region`,
:mod:`geomanip.constraints.position`, :mod:`geomanip.constraints.compile`):

* contact: A's point within 2 cm of B's surface (B's robust axis-aligned box; a plane B: A on
  the plane, as "reaches"); resting on: A over B's top face, 0–3 cm above it (a plane B:
  0–3 cm above the plane, on its free side);
* inside: A's point in B's disk when B names an opening / ring / rim / hoop / hole (within
  the rim, within 3 cm of its plane), else at least 1 cm deep in B's box;
* clearance: A's point at least d (default 3 cm) outside B's box, or above B's plane;
* two aligned points: the line through them along the named axis (x, y, z), by default the
  vertical — A directly above or below B; "horizontally aligned" and "level with": the same
  height;
* press B by d: move from the stage start towards B's point and d past it;
* near / close to / next to: within 5 cm (:data:`NEAR_DISTANCE_M`); "within d of": within d;
* striking ("hits", "strikes", "knocks", "taps", "bumps", "pushes against"): A reaches B's
  point (on B's plane for a plane B); with a depth, a press of B by it;
* "A is on / along the axis (normal, centre line) of B": A on that line (colinear); with a
  second clause on a side, "A is on the axis of B, d in front of B": A directly in front of B
  by d (the line through B along the side's direction, which stands for B's axis);
* geometry words: a reference's word the feature vocabulary does not know is replaced, after
  matching, by the known word it means or by the centre (:func:`known_geometry`), so a
  typed relation always compiles ("the bottom board of the middle stack" → its bottom surface);
* return: back to A's stage-start point (the robot: the episode's home pose when given).

A description that maps to no relation raises :class:`~geomanip.errors.RelationError` listing
the supported forms (:data:`SUPPORTED_FORMS`), so a repair loop can feed it back to a model.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from geomanip.constraints.region import DEFAULT_CLEARANCE_M
from geomanip.constraints.relation_types import (
    AlignAxis,
    Aligned,
    AngleKind,
    Angular,
    Clearance,
    Coincide,
    Colinear,
    Contact,
    Distance,
    Inside,
    Intersect,
    Move,
    Orbit,
    Positional,
    Press,
    Relation,
    Remains,
    Return,
    Rotate,
)
from geomanip.constraints.units import Band, BandKind, Dimension, find_quantity, words_to_digits
from geomanip.errors import GeometryError, ProgramError, RelationError
from geomanip.geometry.features import (
    FeatureKind,
    Side,
    canonical_geometry_word,
    geometry_kind,
    is_geometry_word,
)
from geomanip.program.ir import DEFAULT_GEOMETRY, ROBOT_OBJECT, Constraint, GeometricRef
from geomanip.program.refs import parse_ref

log = logging.getLogger(__name__)

SUPPORTED_FORMS = """supported relations (A, B are "the <geometry> of the <part> of the <object>"):
  A is parallel to B | A is perpendicular to B | A is vertical | A is horizontal
  A is [directly] above | below | over | under | higher than | lower than | to the left of |
      to the right of | in front of | behind B
      [by 10 cm | around 10 cm | more than 10 cm | at least 10 cm | less than 10 cm |
       between 2 and 5 cm | 2-5 cm | from 2 cm to 5 cm]
  A is at a height of 20 cm above B | A is 20 cm above B | A is at least 10 cm above B
  A is above its initial position by 20 cm | A moves up | down | left | right | forward | backward by 10 cm
  A is raised | lifted | lowered by 10 cm | lift A by 10 cm
  A returns to its initial position | A moves back to where it started | A is at its initial position
  the distance between A and B is around 20 cm | the distance between A and B remains unchanged
  A is within 3 cm of B | A is near | close to | next to B [by 0 cm = coincide]
  A is colinear with B [by 10 cm]   (one of A, B an axis, normal or heading direction;
      a perceived normal points out of its object, so "by 10 cm" is outside)
  A is aligned with B [along the x | y | z axis]   (two points: the line through them along
      the axis, default the vertical: A directly above / below B) | A is vertically aligned
      with B | A is level with | flush with | at the same height as B | A is centered on B
  A reaches | coincides with | is at B | A hits | strikes | knocks | taps | pushes against B
      (A reaches B's point; "strikes B by 2 cm" presses B by 2 cm)
  A is on | along the axis | normal of B   (colinear) | A is on the axis of B, 10 cm in front of B
      (directly in front of B by 10 cm: on the line through B along that side)
  A touches | is in contact with | is touching B   (within 2 cm of B's surface)
  A rests on | is on | lies on B   (over B's top face, at most 3 cm above it)
  A is inside | within | in | into B   (B's box, or the disk of an opening / ring / rim / hoop)
  A avoids collision with | does not touch | is clear of B [by at least 5 cm]   (default 3 cm)
  A presses | pushes B by 2 cm | B is pressed by 2 cm   (past B's point along A→B)
  A intersects B
  A rotates around B by 30 degrees   (B an axis or normal; "clockwise" negates; "to the left",
      "to the right", "toward / away from the robot", "upwards" set the way A sets off)
  A orbits B by 30 degrees
  A moves towards | away from B [by 30 cm] | A approaches B
  A remains <any of the above>   (the path form)
  geometry words: center, axis, normal, plane, top | bottom | front | back | left | right
      surface | face | side, vertical axis, horizontal plane, edge, tip, rim, opening, ring …"""

GRIPPER_CENTER = GeometricRef("center", "gripper", ROBOT_OBJECT)
"""The default subject of an imperative description with no subject."""


# --------------------------------------------------------------------------- references

def _private_split_ref(text: str) -> GeometricRef:
    """Plain reader "the g of the p of the o" that keeps one-letter objects ("the center of A"),
    which the program parser reads as an article; used when that parser refuses a text."""
    pieces = [re.sub(r"^(?:the\s+)+", "", p.strip()) for p in re.split(r"\bof\b", text)]
    pieces = [p for p in pieces if p]
    if not pieces:
        raise RelationError(f"empty reference in {text!r}")
    if len(pieces) >= 3:
        return GeometricRef(pieces[0], " of ".join(pieces[1:-1]), pieces[-1])
    if len(pieces) == 2:
        if is_geometry_word(pieces[0]) and pieces[0] not in ("surface", "face", "edge", "tip", "handle", "body"):
            return GeometricRef(pieces[0], "body", pieces[1])
        return GeometricRef(DEFAULT_GEOMETRY, pieces[0], pieces[1])
    return GeometricRef(DEFAULT_GEOMETRY, "body", pieces[0])


def known_geometry(ref: GeometricRef) -> GeometricRef:
    """``ref`` with a geometry word the feature computation knows, so that what the static
    check reads is what runs: a known word stays; an unknown one becomes the word it means
    (:func:`~geomanip.geometry.features.canonical_geometry_word`: "the bottom board of the
    middle stack" → its "bottom surface", "the hinge axis of the door" → its "axis"), else the
    centre (:data:`~geomanip.program.ir.DEFAULT_GEOMETRY`), logged. The part and object never
    change (they name the cloud). The robot's own references are left as written: their
    geometry is the gripper frame, read from the words."""
    if ref.obj == ROBOT_OBJECT or is_geometry_word(ref.geometry):
        return ref
    word = canonical_geometry_word(ref.geometry)
    if word is None:
        log.info("unknown geometry word %r in %r: its centre", ref.geometry, ref.text)
        word = DEFAULT_GEOMETRY
    return GeometricRef(word, ref.part, ref.obj)


def read_ref(text: str) -> GeometricRef:
    """A reference from words, with the program's reference parser."""
    text = text.strip().strip(",;:").strip()
    if not text:
        raise RelationError("a reference is missing\n" + SUPPORTED_FORMS)
    try:
        return parse_ref(text)
    except ProgramError as exc:
        # The program parser drops articles, so a one-letter object "a" vanishes ("the
        # center of a"); the plain splitter keeps it. Anything else is a real problem.
        try:
            return _private_split_ref(text)
        except RelationError:
            raise RelationError(f"cannot read the reference {text!r}: {exc}") from exc


def _is_direction_like(ref: GeometricRef) -> bool:
    """True for references that denote a direction or a plane (usable as a line)."""
    try:
        return geometry_kind(ref.geometry) is not FeatureKind.POINT
    except GeometryError:
        return False


_SURFACE_PART = re.compile(r"\b(?:surface|face|floor|wall|plane|tabletop|countertop)\b")


def is_plane_ref(ref: GeometricRef) -> bool:
    """A plane: a PLANE geometry word, or the default "area" of a surface-like part
    ("touches the surface of the table" means the table's plane, not its centroid)."""
    if ref.obj == ROBOT_OBJECT:
        return False
    try:
        if geometry_kind(ref.geometry) is FeatureKind.PLANE:
            return True
    except GeometryError:
        return False
    return ref.geometry == DEFAULT_GEOMETRY and _SURFACE_PART.search(ref.part) is not None


def _match_score(ref: GeometricRef, cand: GeometricRef) -> int:
    if ref == cand:
        return 100
    if ref.part == cand.part and ref.obj == cand.obj:
        return 60
    if ref.part == cand.part and ref.obj.startswith(cand.obj + " "):
        # A verb the splitter left on the object: "… of the basketball hovers at 10 cm over …"
        # reads object "basketball hovers"; the tuple names "basketball".
        return 55
    if is_robot_part(ref):
        return 0  # the robot's own parts need no cloud: never re-matched
    words = f" {ref.geometry} {ref.part} {ref.obj} "
    named = f" {cand.part} " in words
    if ref.obj == cand.obj and named:
        return 50
    if ref.obj == cand.obj and cand.part == "body" and ref.part == "body":
        return 45
    if named and cand.part != "body":
        return 30
    if ref.part == cand.part and cand.part != "body":
        return 20
    if ref.obj == cand.obj and set(ref.part.split()) & set(cand.part.split()):
        return 15
    return _overlap_score(ref, cand)


_COLOURS = frozenset(
    {
        "red", "blue", "green", "yellow", "black", "white", "grey", "gray", "orange", "purple",
        "pink", "brown", "silver", "gold", "cyan", "magenta", "violet", "beige",
    }
)  # fmt: skip
_NAME_STOP = frozenset({"the", "of", "a", "an", "body", "part", "object", "its"})


def _name_tokens(ref: GeometricRef) -> set[str]:
    return {w for w in f"{ref.part} {ref.obj}".split() if w not in _NAME_STOP}


def _overlap_score(ref: GeometricRef, cand: GeometricRef) -> int:
    """The last tier: the names share words ("the center of the button" and "the center of
    the body of the red button"; "the red button" and "the red button of the button"), and
    name no different colours. 5 + 2 per shared word (at most 14)."""
    if ref.obj == cand.obj:
        return 0  # the same object, other parts: not a naming variant
    a, b = _name_tokens(ref), _name_tokens(cand)
    shared = a & b
    if not shared or shared <= _COLOURS:
        return 0
    ca, cb = a & _COLOURS, b & _COLOURS
    if ca and cb and not (ca & cb):
        return 0
    return min(14, 5 + 2 * len(shared))


def is_robot_part(ref: GeometricRef) -> bool:
    """True for the robot's own parts: object "robot" and a part naming the gripper."""
    return ref.obj == ROBOT_OBJECT and _ROBOT_PART.search(ref.part) is not None


_ROBOT_PART = re.compile(r"\b(?:gripper|approach|binormal|hand|end effector|end-effector|fingers?|eef)\b")


def resolve_ref(ref: GeometricRef, tuple_refs: Sequence[GeometricRef]) -> GeometricRef:
    """``ref`` matched to the tuple's references (see the module docstring)."""
    best, best_score = None, 0
    for cand in tuple_refs:
        s = _match_score(ref, cand)
        if s > best_score:
            best, best_score = cand, s
    if best is None:
        return ref
    geometry = ref.geometry
    keep_words = is_geometry_word(ref.geometry) and not (
        ref.geometry == DEFAULT_GEOMETRY and best.geometry != DEFAULT_GEOMETRY
    )
    if not keep_words:
        geometry = best.geometry
    if best_score < 60 and not is_geometry_word(ref.geometry):
        geometry = best.geometry
    return GeometricRef(geometry, best.part, best.obj)


# --------------------------------------------------------------------------- parsing

@dataclass(frozen=True)
class _Text:
    """A normalised description and whether it is a path ("remains") form."""

    text: str
    remains: bool


_REMAINS = re.compile(r"\b(?:remains?|remained|stays?|stayed|keeps?(?: being)?|kept|maintains?|continues? to be)\b")
_FILLER_HEAD = re.compile(r"^(?:(?:is|are|be|being|should be|must be|will be|to|with|from|and|,)\s+)+")
_FILLER_TAIL = re.compile(r"(?:\s+(?:is|are|be|should be|must be|will be|should|must|which|that|,))+$")


_SCIENTIFIC = re.compile(r"(?<![\w.])\d+(?:\.\d*)?[eE][-+]?\d+\b")


def normalize_description(description: str) -> _Text:
    """Lower case, single spaces, no end punctuation; "remains" → "is" (path form)."""
    text = description.replace("`", "").replace("’", "'").replace("−", "-").replace("–", "-")
    text = " ".join(text.lower().split())
    text = text.strip(" .;:!\"'")
    text = re.sub(r"\bco-?llinear\b|\bco-linear\b", "colinear", text)
    text = re.sub(r"\s*°", "°", text)
    text = words_to_digits(text)
    # Scientific notation ("9.13e-05 rad") → positional digits, so the exponent's sign is not
    # read as a range ("9.13 e - 05") and every number below is plain decimal.
    text = _SCIENTIFIC.sub(lambda m: np.format_float_positional(float(m.group(0)), trim="-"), text)
    remains = False
    m = _REMAINS.search(text)
    if m:
        remains = True
        text = text[: m.start()] + "is" + text[m.end() :]
        text = re.sub(r"\bis (?:to be|being) ", "is ", text)
    return _Text(text, remains)


def _clean(chunk: str) -> str:
    chunk = chunk.strip(" ,;:")
    chunk = _FILLER_HEAD.sub("", chunk + " ").strip()
    chunk = _FILLER_TAIL.sub("", " " + chunk).strip()
    return chunk.strip(" ,;:")


def _cut_quantity(text: str, dim: Dimension | None) -> tuple[str, Band | None]:
    q = find_quantity(text, dim)
    if q is None:
        return text, None
    rest = (text[: q.start] + " " + text[q.end :]).strip()
    return " ".join(rest.split()), q.band


_STRAY_VERB = re.compile(r"\b(?:is|are|should|must|remains?)\b")

_INITIAL = re.compile(
    r"^(?:its|the|their|his|her)?\s*(?:own\s+)?(?:initial|original|previous|starting|start|old|former)"
    r"\s+(?:position|pose|location|place|height)(?:\s+of\s+.+)?$|^where it (?:was|started)$"
)


class _Reader:
    """Reads the references of one description and resolves them against the tuple."""

    def __init__(self, tuple_refs: Sequence[GeometricRef]) -> None:
        self.tuple_refs = tuple(tuple_refs)

    def ref(self, chunk: str, subject: GeometricRef | None = None) -> GeometricRef:
        chunk = _clean(chunk)
        if _STRAY_VERB.search(chunk):
            raise RelationError(
                f"the reference {chunk!r} still holds a verb: write one relation per constraint, "
                "its references as 'the <geometry> of the <part> of the <object>'"
            )
        if subject is not None:
            if chunk in ("it", "itself"):
                return subject
            m = re.match(r"^(?:its|their)\s+(.+)$", chunk)
            if m:
                chunk = f"the {m.group(1)} of the {subject.obj}"
        # matched with the words as written, then made computable (:func:`known_geometry`)
        return known_geometry(resolve_ref(read_ref(chunk), self.tuple_refs))

    def subject(self, chunk: str, others: Sequence[GeometricRef]) -> GeometricRef:
        chunk = _clean(chunk)
        if chunk:
            return self.ref(chunk)
        used = {o.part_ref for o in others}
        for r in self.tuple_refs:
            if r.part_ref not in used:
                return known_geometry(r)
        return GRIPPER_CENTER


_SIDE_PATTERNS: tuple[tuple[re.Pattern[str], Side], ...] = tuple(
    (re.compile(p), s)
    for p, s in (
        (r"\b(?:on top of|above|over|higher than|atop)\b", Side.TOP),
        (r"\b(?:below|beneath|underneath|under|lower than)\b", Side.BOTTOM),
        (r"\b(?:to the|on the|at the)\s+left(?:\s+side)?\s+of\b|(?<=\bis )left of\b", Side.LEFT),
        (r"\b(?:to the|on the|at the)\s+right(?:\s+side)?\s+of\b|(?<=\bis )right of\b", Side.RIGHT),
        (r"\bin front of\b|(?<=\bis )front of\b", Side.FRONT),
        (r"\bbehind\b|\bin back of\b|\bat the back of\b", Side.BACK),
    )
)
_DIRECTLY = re.compile(
    r"(?:\b(?:directly|exactly|right|straight|vertically|immediately|precisely|just|centered|centred)\s+)$"
)
_MOVE_SIDE = {
    "up": Side.TOP, "upward": Side.TOP, "upwards": Side.TOP, "higher": Side.TOP,
    "down": Side.BOTTOM, "downward": Side.BOTTOM, "downwards": Side.BOTTOM, "lower": Side.BOTTOM,
    "left": Side.LEFT, "leftward": Side.LEFT, "leftwards": Side.LEFT,
    "right": Side.RIGHT, "rightward": Side.RIGHT, "rightwards": Side.RIGHT,
    "forward": Side.FRONT, "forwards": Side.FRONT, "front": Side.FRONT,
    "backward": Side.BACK, "backwards": Side.BACK, "back": Side.BACK,
}  # fmt: skip

_ROTATE = re.compile(r"\b(?:rotates?|rotated|rotating|turns?|turned|turning|tilts?|tilted|tilting|spins?|spun|twists?|twisted)\b")
_ORBIT = re.compile(r"\b(?:orbits?|orbited|orbiting|revolves?|revolved|circles?)\b")
_MOVE = re.compile(r"\b(?:moves?|moved|moving|shifts?|shifted|goes|go|slides?|slid|translates?|translated|pulls?|pulled|pushes?|pushed|lifts?|lifted|lowers?|lowered|raises?|raised|brings?|brought)\b")
_MOVE_HOW = re.compile(
    r"\b(?P<toward>towards?|closer to|nearer to|in the direction of)\b|"
    r"\b(?P<away>away from|further from|farther from|apart from|back from|backwards? from|against|backwards?|opposite to)\b"
)
_MOVE_DIR = re.compile(r"\b(" + "|".join(sorted(_MOVE_SIDE, key=len, reverse=True)) + r")\b")
_COLINEAR = re.compile(
    r"\b(?:colinear|aligned|in line|in a line|lined up|on the same line)(?:\s+(?:with|to))?\b"
    r"|\b(?:points?|pointing|aims?|aiming|is directed|directed)\s+(?:at|to|towards?)\b|\b(?:faces|facing)\b"
    r"|\b(?:is|are|be|lies|lie|lying|sits|sit|located|positioned|placed)\s+(?:exactly\s+|directly\s+|right\s+)?"
    r"(?:on|along)(?=\s+(?:the\s+)?(?:[a-z]+\s+)?(?:axis|center line|centre line|centerline|normal)\s+of\b)"
)
_ANGULAR = re.compile(r"\b(parallel|perpendicular|orthogonal|normal)\s+(?:to|with)\b")
_UPRIGHT = re.compile(r"\b(vertical|vertically|upright|horizontal|horizontally|level|flat)\s*$")
_INTERSECT = re.compile(r"\b(?:intersects?|intersected|intersecting|crosses|crossing|pierces?|passes through|goes through|cuts? through|cuts? into|penetrates?)(?:\s+with)?\b")
_REACH = re.compile(
    r"\b(?:reach(?:es|ed)?|coincides?(?: with)?|coincident with|touch(?:es|ed)?|contacts?|meets?|"
    r"arrives? at|aligns? to|is at|are at|is on|rests? on|lands? on|"
    r"(?:moves?|moved|goes|go|gets?|got|comes?) (?:in)?to)\b"
)
_DISTANCE = re.compile(
    r"^(?:the\s+)?distance\s+(?:between|from)\s+(?P<a>.+?)\s+(?:and|to)\s+(?P<b>.+?)"
    r"(?:\s+(?:is|are|should be|must be|be|equals?|stays?)\b(?P<rest>.*))?$"
)
_DISTANCE_FROM = re.compile(
    r"^(?P<a>.+?)\s+(?:is|are|be|stays?)\s+(?:at\s+)?(?:a\s+)?(?:distance\s+)?(?:away\s+)?from\s+(?P<b>.+)$"
)
_UNCHANGED = re.compile(r"\b(?:unchanged|the same|same|constant|fixed|unchanging|as before|invariant)\b")
_PREP_AXIS = re.compile(r"\b(?:around|about|along|on|with respect to|relative to|w\.r\.t\.)\b")
_CLOCKWISE = re.compile(r"\b(counter-?clockwise|anti-?clockwise|clockwise|ccw|cw)\b")

_RETURN = re.compile(
    r"\b(?:returns?|returned|returning|(?:moves?|moved|goes|go|comes?|came|gets?|got|is brought|brought)\s+back)"
    r"(?:\s+to)?\s+(?:(?:its|the|their)\s+)?(?:own\s+)?(?:initial|original|starting|start|home|previous|rest)\s+"
    r"(?:position|pose|location|place|point|configuration|state)(?:\s+of\s+.+)?$"
    r"|\b(?:returns?|returned|(?:moves?|moved|goes|go|comes?|gets?)\s+back)\s+(?:to\s+)?(?:where it (?:was|started|began)|home)$"
    r"|\b(?:is|are)\s+(?:back\s+)?(?:at|in)\s+(?:its|the|their)\s+(?:own\s+)?(?:initial|original|starting|start)\s+"
    r"(?:position|pose|location|place)$"
    r"|\breturns?$"
)
_CLEAR = re.compile(
    r"\b(?:avoids?|avoiding|avoided)(?:\s+(?:any\s+)?(?:collisions?|colliding|contact|touching|hitting|bumping))?"
    r"(?:\s+(?:with|into))?\b"
    r"|\b(?:does|do|did|should|must|will|shall|can)\s+not\s+(?:touch|collide with|hit|contact|bump into|"
    r"come into contact with|make contact with)\b"
    r"|\b(?:doesn't|don't|never)\s+(?:touch|collide with|hit|contact|bump into|come into contact with)(?:es)?\b"
    r"|\b(?:is|are|be)\s+not\s+(?:touching|in contact with|colliding with)\b"
    r"|\b(?:clear of|without (?:touching|colliding with|hitting)|out of contact with)\b"
    r"|\b(?:at\s+)?a\s+safe\s+distance\s+(?:away\s+)?from\b|\bsafely\s+away\s+from\b"
)
_PRESS = re.compile(r"\b(?:press(?:es|ed|ing)?|depress(?:es|ed|ing)?|push(?:es|ed|ing)?)\b")
_PUSH = re.compile(r"\bpush(?:es|ed|ing)?\b")
_PRESS_FILLER = re.compile(
    r"^(?:\s*\b(?:down|in|inwards?|on|onto|against|into|upon|further|fully|the button)\b)+"
)
_APPROACH = re.compile(r"\bapproach(?:es|ed|ing)\b")
_STRIKE = re.compile(
    r"(?:\b(?:hits?|strikes?|struck|knocks?|knocked|taps|tapped|bumps?|bumped|smacks?|smacked|bangs|banged|"
    r"whacks?|whacked|impacts|impacted)"
    r"|\b(?:is|are)\s+(?:hitting|striking|knocking|tapping|bumping|smacking|banging|whacking|impacting))"
    r"(?:\s+(?:on|onto|against|into|at|upon))?\b"
    r"|\b(?:push(?:es|ed|ing)?|press(?:es|ed|ing)?|leans?|leaning|butts?)\s+(?:up\s+)?against\b"
)
"""Verbs of striking ("A hits / strikes / knocks / taps B", "A pushes against B"): A reaches
B's point (a plane B: A on the plane); with a depth ("strikes B by 2 cm"), a press. Forms that
are also nouns or adjectives ("the tap", "pounds", "the striking face") are not verbs here:
gerunds count only after "is" ("is hitting"), and a side word ("above") takes precedence."""
_ON_AXIS = re.compile(
    r"^(?P<a>.+?)\s+(?:is|are|be|lies|sits)\s+(?:(?:exactly|directly|right)\s+)?(?:on|along|in line with)\s+"
    r"(?P<line>(?:the\s+)?(?:[a-z]+\s+)?(?:axis|center line|centre line|centerline|line|normal)\s+of\s+.+?)"
    r"\s*(?:,|;|\band\b)\s*(?:and\s+)?(?:is\s+)?(?P<rest>.+)$"
)
"""Two clauses on one point: "A is on the axis of B, 10 cm in front of B" (see
:func:`_parse_on_axis`)."""
_IMPLIED_DIR = re.compile(
    r"\b(?P<up>raises?|raised|raising|lifts?|lifted|lifting|elevates?|elevated|elevating)\b|"
    r"\b(?P<down>lowers|lowered|lowering|drops|dropped|dropping)\b|^(?P<down2>lower|drop)\b"
)
_LEVEL = re.compile(
    r"\b(?:is|are|be)\s+(?:(?:exactly|directly)\s+)?(?P<w>level|flush|even)\s+with\b"
    r"|\b(?:is|are|be)\s+at\s+(?:exactly\s+)?the\s+same\s+(?:height|level|elevation|altitude)\s+(?:as|with)\b"
)
_CENTERED = re.compile(r"\b(?:is|are|be)?\s*(?:centered|centred|concentric)\s+(?:on|over|in|at|with|to|within|inside)\b")
_CONTACT = re.compile(
    r"\b(?:is|are|be)\s+in\s+contact\s+with\b|\b(?:makes?|made|comes?|came)\s+(?:in|into)?\s*contact\s+with\b"
    r"|\btouch(?:es|ed|ing)?\b|\bcontacts?\b|\bcontacting\b"
)
_REST = re.compile(
    r"\b(?:rests?|resting|rested|lies|lying|stands?|standing|placed|put|set|laid|is|are|be)\s+(?:on|onto|upon)\b"
    r"(?!\s+top\s+of\b)"
)
_NEAR = re.compile(
    r"\b(?:is|are|be)\s+(?:(?:very|quite|really)\s+)?(?:near(?:\s+to)?|close(?:\s+to)?|next\s+to|beside|nearby|"
    r"adjacent\s+to|around|of)\b"
)
_IN_THE_MIDDLE = re.compile(r"\b(?:is|are|be)\s+(?:at|in)\s+the\s+(?:middle|center|centre)\s+of\b")
_WITHIN_Q = re.compile(r"\bwithin\s+(?:about\s+|around\s+)?[-+]?\.?\d")
_INSIDE = re.compile(
    r"\b(?:is|are|be|lies|lying|sits?|sitting|stays?|placed|located|positioned|put|goes|go|moves?|moved|"
    r"falls?|fell|drops?|dropped|gets?|got|inserted|contained|held|kept)\s+"
    r"(?:(?:fully|completely|entirely|deep|well)\s+)?(?:inside(?:\s+of)?|within|into|in"
    r"(?!\s+(?:front|contact|line|a line|the direction|the middle of|the center of|the centre of)\b))\b"
    r"|\b(?:enters?|entered|entering)\b"
)
_PUT_INTO = re.compile(
    r"^(?:put|place|insert|drop|lower|dunk|sink|throw|toss|slide|set)\s+(?P<a>.+?)\s+"
    r"(?:inside(?:\s+of)?|into|in)\s+(?P<b>.+)$"
)
_ALIGN_WORD = re.compile(r"\b(?:aligned|aligns?|in line|in a line|lined up)\b")
_ALIGN_AXIS = re.compile(
    r"\s*\b(?:along|on|in)\s+(?:the\s+)?(?:world\s+)?(?P<ax>x|y|z|vertical|gravity|horizontal)"
    r"(?:[\s-]+(?:axis|direction|line))?(?:\s+of\s+.+)?$"
)
_ALIGN_ADVERB = re.compile(r"\b(?P<adv>vertically|horizontally)\s*")
_POS_VERBS = frozenset(
    {
        "is", "are", "be", "moves", "move", "moved", "goes", "hovers", "hover", "hovering",
        "floats", "floating", "held", "positioned", "located", "placed", "situated", "raised",
        "elevated", "lifted", "kept", "sits", "stays", "lies", "remains",
    }
)  # fmt: skip
_HEIGHT_ANYWHERE = re.compile(r"\s+(?:at\s+)?(?:a|the)\s+(?:height|elevation)(?:\s+of)?(?=\s|$)")
_HEIGHT_PHRASE = re.compile(r"\s+(?:at\s+)?(?:a|the)\s+(?:height|elevation|distance|level)(?:\s+of)?\s*$")
NEAR_DISTANCE_M = 0.05
"""The distance of "A is near / close to / next to B" without a quantity: at most 5 cm."""


_VERB_STEMS = (
    "press", "depress", "push", "hit", "strike", "knock", "tap", "pound", "rotate", "turn", "tilt",
    "spin", "twist", "orbit", "revolve", "circle", "move", "shift", "slide", "translate", "pull",
    "lift", "lower", "raise", "bring", "touch", "rest", "return", "approach", "enter", "reach",
    "intersect", "cross", "pierce", "avoid", "clear",
)
_NOUN_AFTER_ARTICLE = re.compile(
    r"\b(?P<art>the|its|their)\s+(?P<w>(?:" + "|".join(_VERB_STEMS) + r")(?:e?s|ed|d|ing)?)\b"
)
"""A relation verb's word right after "the" / "its" / "their" is a noun of a reference ("the
handle of the press", "the push button", "the turn"), never the relation's verb ("a" and "an"
are left out: "the center of A orbits …" names an object A)."""


def _verbs_only(text: str) -> str:
    """``text`` with every relation-verb word that follows an article replaced by ``thing``,
    for choosing the family (:func:`_family`): "the center of the handle of the press is at the
    same height as …" is a level, not a press."""
    return _NOUN_AFTER_ARTICLE.sub(lambda m: f"{m.group('art')} thing", text)


def _error(description: str, why: str) -> RelationError:
    return RelationError(f"cannot read the constraint {description!r}: {why}\n{SUPPORTED_FORMS}")


def _family(text: str) -> str:
    """The keyword family of a normalised description (see the module docstring)."""
    if re.match(r"^(?:the\s+)?distance\s+(?:between|from)\b", text):
        return "distance"
    if _RETURN.search(text):
        return "return"
    if _CLEAR.search(text):
        return "clearance"
    on_axis = _ON_AXIS.match(text)
    if on_axis is not None and any(p.search(on_axis.group("rest")) for p, _ in _SIDE_PATTERNS):
        return "on-axis"
    if _ROTATE.search(text):
        return "rotate"
    if _ORBIT.search(text):
        return "orbit"
    sided = any(p.search(text) for p, _ in _SIDE_PATTERNS)
    if _STRIKE.search(text) and not sided:
        return "strike"
    if _PRESS.search(text) and not _MOVE_HOW.search(text) and not sided and not (
        _PUSH.search(text) and _MOVE_DIR.search(text)
    ):
        return "press"
    if _APPROACH.search(text):
        return "approach"
    if _PUT_INTO.match(text) and not sided:
        return "inside"
    if (
        _MOVE.search(text)
        and (_MOVE_HOW.search(text) or (_MOVE_DIR.search(text) and not sided))
    ) or (_IMPLIED_DIR.search(text) and not sided):
        return "move"
    if _LEVEL.search(text):
        return "level"
    if _CENTERED.search(text) and not sided:
        return "centered"
    if _COLINEAR.search(text):
        return "colinear"
    if _ANGULAR.search(text) or _UPRIGHT.search(text):
        return "angular"
    if _CONTACT.search(text) or (_REST.search(text) and not sided):
        return "contact"
    if sided:
        return "positional"
    try:
        bare, _ = _cut_quantity(text, None)
    except RelationError:
        bare = text
    if _DISTANCE_FROM.match(bare) and not _WITHIN_Q.search(text):
        return "distance"
    if (_WITHIN_Q.search(text) and not _REACH.search(text)) or _NEAR.search(bare):
        return "near"
    if _IN_THE_MIDDLE.search(text):
        return "reach"
    if _INSIDE.search(bare):
        return "inside"
    if _INTERSECT.search(text):
        return "intersect"
    if _REACH.search(text) or re.search(r"\bat\b", text):
        return "reach"
    try:
        bare, _ = _cut_quantity(text, None)
    except RelationError:
        bare = text
    if _DISTANCE_FROM.match(bare):
        return "distance"
    return ""


def parse_description(description: str, refs: Sequence[GeometricRef] = ()) -> Relation:
    """The typed relation of ``description``; ``refs`` are the tuple's references.

    Raises:
        RelationError: the words map to no supported relation, a needed quantity or reference
            is missing, or a unit is unknown; the message lists the supported forms.
    """
    norm = normalize_description(description)
    text = norm.text
    family = _family(_verbs_only(text))
    reader = _Reader(refs)
    try:
        rel = _PARSERS[family](text, reader) if family else None
    except GeometryError as exc:
        raise _error(description, str(exc)) from exc
    except RelationError as exc:
        if SUPPORTED_FORMS in str(exc):
            raise
        raise _error(description, str(exc)) from exc
    if rel is None:
        raise _error(description, "no relation keyword found")
    rel = _known_refs(rel)
    return Remains(rel) if norm.remains and not isinstance(rel, Remains) else rel


def _known_refs(rel: Relation) -> Relation:
    """Every reference of ``rel`` through :func:`known_geometry` (the last guard: whatever
    built a reference, the compiler only sees geometry words it can compute)."""
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(cast(Any, rel)):
        v = getattr(rel, f.name)
        if isinstance(v, GeometricRef):
            k = known_geometry(v)
            if k is not v:
                changes[f.name] = k
        elif f.name == "inner":
            changes[f.name] = _known_refs(v)
    return cast(Relation, dataclasses.replace(cast(Any, rel), **changes)) if changes else rel


def parse_relation(constraint: Constraint) -> Relation:
    """The typed relation of a constraint tuple (its description, matched to its refs)."""
    return parse_description(constraint.description, constraint.refs)


# --------------------------------------------------------------------------- per family

def _split(text: str, m: re.Match[str]) -> tuple[str, str]:
    return text[: m.start()], text[m.end() :]


def _parse_distance(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _DISTANCE.match(body)
    if m:
        a = rd.ref(m.group("a"))
        b = rd.ref(m.group("b"), a)
        rest = m.group("rest") or ""
    else:
        m2 = _DISTANCE_FROM.match(body)
        if m2 is None:
            raise RelationError("expected 'the distance between A and B is …'")
        a = rd.ref(m2.group("a"))
        b = rd.ref(m2.group("b"), a)
        rest = ""
        if band is not None and band.kind is BandKind.MORE_THAN and b.geometry == DEFAULT_GEOMETRY:
            # "at least 5 cm away from the backboard of the hoop": a part, not a point of it,
            # so a clearance from its region (a named point keeps the point distance)
            return Clearance(a, b, band.low)
    if band is None and not _UNCHANGED.search(rest) and rest.strip():
        raise RelationError("a distance needs a quantity ('around 20 cm') or 'unchanged'")
    return Distance(a, b, band)


def _angle_sign(text: str) -> tuple[str, float]:
    m = _CLOCKWISE.search(text)
    if m is None:
        return text, 1.0
    word = m.group(1)
    sign = -1.0 if word in ("clockwise", "cw") else 1.0
    return " ".join((text[: m.start()] + " " + text[m.end() :]).split()), sign


_TURN_TOWARD: tuple[tuple[re.Pattern[str], Side], ...] = tuple(
    (re.compile(r",?\s*\(?\s*\b(?:" + p + r")\b\s*\)?"), s)
    for p, s in (
        (r"(?:to|towards?)\s+(?:the\s+)?left(?:\s+side)?(?!\s+(?:of|end|side of|edge|part|handle|half)\b)|leftwards?", Side.LEFT),
        (r"(?:to|towards?)\s+(?:the\s+)?right(?:\s+side)?(?!\s+(?:of|end|side of|edge|part|handle|half)\b)|rightwards?", Side.RIGHT),
        (r"(?:towards?|to)\s+(?:the\s+)?(?:robot|viewer|camera|front edge of the table)|backwards?", Side.BACK),
        (r"away\s+from\s+(?:the\s+)?(?:robot|viewer|camera)|forwards?", Side.FRONT),
        (r"upwards?", Side.TOP),
        (r"downwards?", Side.BOTTOM),
    )
)
"""World direction words of a turn (x right, y away from the robot, z up): "to the left",
"rightwards", "toward the robot" (−y), "away from the robot" (+y), "upwards" — not a side
of a reference ("to the left of B", "the left end")."""


def turn_toward(text: str) -> tuple[str, Side | None]:
    """``text`` without a turn's direction words, and the direction (the first written)."""
    found: tuple[int, re.Match[str], Side] | None = None
    for pattern, side in _TURN_TOWARD:
        m = pattern.search(text)
        if m is not None and (found is None or m.start() < found[0]):
            found = (m.start(), m, side)
    if found is None:
        return text, None
    _, m, side = found
    return " ".join((text[: m.start()] + " " + text[m.end() :]).split()), side


def _parse_turn(text: str, rd: _Reader, verb: re.Pattern[str], orbit: bool) -> Relation:
    body, band = _cut_quantity(text, Dimension.ANGLE)
    body, sign = _angle_sign(body)
    body, toward = turn_toward(body)
    m = verb.search(body)
    assert m is not None
    before, after = _split(body, m)
    before = _clean(before)
    p = _PREP_AXIS.search(after)
    if before:
        other_text = after[p.end() :] if p else after
        subj_text = before
    elif p is not None and _clean(after[: p.start()]):
        subj_text, other_text = after[: p.start()], after[p.end() :]
    else:
        subj_text, other_text = "", (after[p.end() :] if p else after)
    if band is None:
        if not orbit:
            raise RelationError("a rotation needs an angle ('by 30 degrees')")
        band = Band.exactly(math.radians(30.0), Dimension.ANGLE)
        log.info("orbit without an angle: using the paper's 30 degrees")
    if band.dimension is not Dimension.ANGLE:
        raise RelationError("a rotation needs an angle, not a length ('by 30 degrees')")
    if not _clean(other_text):
        raise RelationError("a rotation needs an axis ('around the axis of the hinge of the door')")
    angle = sign * band.nominal
    if subj_text.strip():
        a = rd.ref(subj_text)
        other = rd.ref(other_text, a)
    else:
        other = rd.ref(other_text)
        a = rd.subject("", [other])
    return Orbit(a, other, angle, toward) if orbit else Rotate(a, other, angle, toward)


def _parse_rotate(text: str, rd: _Reader) -> Relation:
    return _parse_turn(text, rd, _ROTATE, orbit=False)


def _parse_orbit(text: str, rd: _Reader) -> Relation:
    return _parse_turn(text, rd, _ORBIT, orbit=True)


def _parse_move(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _MOVE.search(body) or _IMPLIED_DIR.search(body)
    assert m is not None
    before, after = _split(body, m)
    how = _MOVE_HOW.search(after)
    if how is not None:
        subj_text = before if _clean(before) else after[: how.start()]
        other_text = after[how.end() :]
        if _clean(other_text):
            toward = how.group("toward") is not None
            if _clean(subj_text):
                a = rd.ref(subj_text)
                b = rd.ref(other_text, a)
            else:
                b = rd.ref(other_text)
                a = rd.subject("", [b])
            return Move(a, b, toward, band)
    d = _MOVE_DIR.search(after)
    if d is None:
        implied = _IMPLIED_DIR.search(body)
        if implied is None:
            raise RelationError("a move needs 'towards B', 'away from B' or a direction (up, left, …)")
        side = Side.TOP if implied.group("up") else Side.BOTTOM
        i_before, i_after = _split(body, implied)
        subj_text = i_after if _clean(i_after) else i_before
        a = rd.subject(subj_text, [])
        return Positional(a, a, side, band, directly=True, b_initial=True)
    subj_text = before if _clean(before) else after[: d.start()]
    a = rd.subject(subj_text, [])
    return Positional(a, a, _MOVE_SIDE[d.group(1)], band, directly=True, b_initial=True)


def _parse_colinear(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _COLINEAR.search(body)
    assert m is not None
    aligned = _ALIGN_WORD.search(m.group(0)) is not None
    before, after = _split(body, m)
    axis: AlignAxis | None = None
    if aligned:
        before, axis_b = _align_axis(before)
        after, axis_a = _align_axis(after)
        axis = axis_a or axis_b
    a = rd.ref(before)
    b = rd.ref(after, a)
    two_points = not _is_direction_like(a) and not _is_direction_like(b)
    if aligned and two_points and (axis is not None or a.obj != ROBOT_OBJECT):
        if _is_zero(band) or band is None:
            return Aligned(a, b, axis or AlignAxis.Z)
        raise RelationError(
            "two aligned points take no distance; write 'A is directly above B by 10 cm'"
        )
    if _is_direction_like(b):
        return Colinear(b, a, band)
    if _is_direction_like(a):
        return Colinear(a, b, band)
    if a.obj == ROBOT_OBJECT:
        return Colinear(a, b, band)
    raise RelationError(
        "colinear needs an axis, normal or heading direction on one side "
        "('the heading direction of the gripper approach of the robot is colinear with …')"
    )


def _parse_angular(text: str, rd: _Reader) -> Relation:
    m = _ANGULAR.search(text)
    if m is not None:
        word = m.group(1)
        kind = AngleKind.PARALLEL if word == "parallel" else AngleKind.PERPENDICULAR
        before, after = _split(text, m)
        a = rd.ref(before)
        return Angular(kind, a, rd.ref(after, a))
    u = _UPRIGHT.search(text)
    assert u is not None
    word = u.group(1)
    kind = AngleKind.PARALLEL if word.startswith(("vertical", "upright")) else AngleKind.PERPENDICULAR
    return Angular(kind, rd.ref(text[: u.start()]), None)


def _parse_positional(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    found: tuple[re.Match[str], Side] | None = None
    for pat, side in _SIDE_PATTERNS:
        m = pat.search(body)
        if m is not None and (found is None or m.start() < found[0].start()):
            found = (m, side)
    if found is None:
        raise RelationError("no side word (above, below, to the left of, …)")
    m, side = found
    before, after = _split(body, m)
    before = _strip_position_fillers(before) + " "
    directly = False
    dm = _DIRECTLY.search(before)
    if dm is not None:
        directly = True
        before = _strip_position_fillers(before[: dm.start()])
    a = rd.ref(before)
    other = _clean(_HEIGHT_ANYWHERE.sub(" ", after))
    if not other or _INITIAL.match(other):
        return Positional(a, a, side, band, directly, b_initial=True)
    return Positional(a, rd.ref(other, a), side, band, directly)


def _strip_position_fillers(before: str) -> str:
    """``before`` without the verbs and height phrases that precede a side word ("… is held
    at a height of" → "…")."""
    text = before.rstrip()
    while True:
        m = _HEIGHT_PHRASE.search(text)
        if m is not None:
            text = text[: m.start()].rstrip()
            continue
        head, _, last = text.rpartition(" ")
        if head and last in _POS_VERBS:
            text = head.rstrip()
            continue
        return text


def _band_or(band: Band | None, default: Band) -> Band:
    return default if band is None else band


def _is_zero(band: Band | None) -> bool:
    return band is not None and band.low == band.high == 0.0


def _parse_return(text: str, rd: _Reader) -> Relation:
    m = _RETURN.search(text)
    assert m is not None
    return Return(rd.subject(text[: m.start()], []))


def _parse_clearance(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _CLEAR.search(body)
    assert m is not None
    before, after = _split(body, m)
    after = re.sub(r"^\s*(?:with|into|of)\b", "", after)
    other = rd.ref(after) if not _clean(before) else None
    a = rd.ref(before) if _clean(before) else rd.subject("", [other] if other else [])
    b = other if other is not None else rd.ref(after, a)
    d = DEFAULT_CLEARANCE_M if band is None else (band.low if band.kind is not BandKind.LESS_THAN else band.high)
    return Clearance(a, b, float(d))


def _parse_press(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _PRESS.search(body)
    assert m is not None
    before, after = _split(body, m)
    after = _PRESS_FILLER.sub("", after.strip())
    if band is None:
        raise RelationError("a press needs a depth ('presses the button by 2 cm')")
    if _clean(after):
        if _clean(before):
            a = rd.ref(before)
            return Press(a, rd.ref(after, a), band)
        b = rd.ref(after)
        return Press(rd.subject("", [b]), b, band)
    if not _clean(before):
        raise RelationError("a press needs what is pressed ('the gripper presses the button by 2 cm')")
    b = rd.ref(before)  # the passive "B is pressed by 2 cm"
    return Press(rd.subject("", [b]), b, band)


def _parse_strike(text: str, rd: _Reader) -> Relation:
    """"A hits / strikes / knocks / taps / pushes against B": A reaches B's point, or, with a
    depth ("strikes B by 2 cm"), presses B by it."""
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _STRIKE.search(body)
    assert m is not None
    before, after = _split(body, m)
    a = rd.subject(before, [])
    b = rd.ref(after, a)
    if band is not None and not _is_zero(band):
        return Press(a, b, band)
    return Coincide(a, b)


_IT = re.compile(r"\b(?:it|its center|its centre|itself)\s*$")


def _parse_on_axis(text: str, rd: _Reader) -> Relation:
    """"A is on the axis of B, d <side> B" (or "… and d <side> of it"): A directly on that
    side of B by d — on the line through B along the side's direction, d away. The second
    clause's "it" is B."""
    m = _ON_AXIS.match(text)
    assert m is not None
    line = rd.ref(m.group("line"))
    rest = m.group("rest")
    subject = m.group("a")
    inner = _parse_positional(f"{subject} is {rest}", rd)
    if not isinstance(inner, Positional):
        raise RelationError("expected 'A is on the axis of B, 10 cm in front of B'")
    b = GeometricRef("center", line.part, line.obj) if inner.b_initial or _IT.search(rest) else inner.b
    return Positional(inner.a, b, inner.side, inner.band, directly=True)


def _parse_approach(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _APPROACH.search(body)
    assert m is not None
    before, after = _split(body, m)
    if _clean(before):
        a = rd.ref(before)
        return Move(a, rd.ref(after, a), True, band)
    b = rd.ref(after)
    return Move(rd.subject("", [b]), b, True, band)


def _parse_level(text: str, rd: _Reader) -> Relation:
    m = _LEVEL.search(text)
    assert m is not None
    before, after = _split(text, m)
    a = rd.ref(before)
    b = rd.ref(after, a)
    if m.group("w") == "flush" and is_plane_ref(b):
        return Coincide(a, b)
    return Aligned(a, b, AlignAxis.LEVEL)


def _parse_centered(text: str, rd: _Reader) -> Relation:
    m = _CENTERED.search(text)
    assert m is not None
    before, after = _split(text, m)
    a = rd.ref(before)
    return Aligned(a, rd.ref(after, a), AlignAxis.Z)


_AXES = {"x": AlignAxis.X, "y": AlignAxis.Y, "z": AlignAxis.Z, "vertical": AlignAxis.Z,
         "gravity": AlignAxis.Z, "horizontal": AlignAxis.LEVEL}  # fmt: skip


def _align_axis(text: str) -> tuple[str, AlignAxis | None]:
    """The axis words of an alignment cut out of ``text`` ("along the x axis", "vertically")."""
    axis: AlignAxis | None = None
    m = _ALIGN_AXIS.search(text)
    if m is not None:
        axis = _AXES[m.group("ax")]
        text = text[: m.start()]
    adv = _ALIGN_ADVERB.search(text)
    if adv is not None:
        if axis is None:
            axis = AlignAxis.Z if adv.group("adv") == "vertically" else AlignAxis.LEVEL
        text = text[: adv.start()] + text[adv.end() :]
    return " ".join(text.split()), axis


def _parse_contact(text: str, rd: _Reader) -> Relation:
    m = _CONTACT.search(text)
    rest = _REST.search(text)
    on_top = m is None or (rest is not None and rest.start() < m.start())
    hit = rest if on_top else m
    assert hit is not None
    before, after = _split(text, hit)
    a = rd.ref(before)
    b = rd.ref(after, a)
    if is_plane_ref(b) and not is_plane_ref(a) and not on_top:
        return Coincide(a, b)
    return Contact(a, b, on_top)


def _parse_near(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    m = _NEAR.search(body)
    if m is None:
        raise RelationError("expected 'A is near B' or 'A is within 3 cm of B'")
    before, after = _split(body, m)
    a = rd.ref(before)
    b = rd.ref(re.sub(r"^\s*(?:to|of|with)\b", "", after), a)
    if _is_zero(band):
        return Coincide(a, b)
    return Distance(a, b, _band_or(band, Band.less_than(NEAR_DISTANCE_M)))


def _parse_inside(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    put = _PUT_INTO.match(body)
    if put is not None:  # "put the ball into the hoop"
        a = rd.ref(put.group("a"))
        return Inside(a, rd.ref(put.group("b"), a))
    m = _INSIDE.search(body)
    assert m is not None
    before, after = _split(body, m)
    a = rd.subject(before, [])
    return Inside(a, rd.ref(after, a))


def _parse_intersect(text: str, rd: _Reader) -> Relation:
    m = _INTERSECT.search(text)
    assert m is not None
    before, after = _split(text, m)
    a = rd.ref(before)
    return Intersect(a, rd.ref(after, a))


def _parse_reach(text: str, rd: _Reader) -> Relation:
    body, band = _cut_quantity(text, Dimension.LENGTH)
    mid = _IN_THE_MIDDLE.search(body)
    if mid is not None:  # "A is in the middle of B": A at B's centre
        before, after = _split(body, mid)
        a = rd.ref(before)
        b = rd.ref(after, a)
        return Coincide(a, GeometricRef("center", b.part, b.obj))
    m = _REACH.search(body) or re.search(r"\bat\b", body)
    if m is None:
        raise RelationError("no reach keyword (reaches, coincides with, is at)")
    before, after = _split(body, m)
    a = rd.ref(before)
    b = rd.ref(after, a)
    if band is None or _is_zero(band):
        return Coincide(a, b)
    return Distance(a, b, band)  # "A reaches B within 2 cm"


_PARSERS = {
    "strike": _parse_strike,
    "on-axis": _parse_on_axis,
    "distance": _parse_distance,
    "return": _parse_return,
    "clearance": _parse_clearance,
    "press": _parse_press,
    "approach": _parse_approach,
    "level": _parse_level,
    "centered": _parse_centered,
    "contact": _parse_contact,
    "near": _parse_near,
    "inside": _parse_inside,
    "rotate": _parse_rotate,
    "orbit": _parse_orbit,
    "move": _parse_move,
    "colinear": _parse_colinear,
    "angular": _parse_angular,
    "positional": _parse_positional,
    "intersect": _parse_intersect,
    "reach": _parse_reach,
}
