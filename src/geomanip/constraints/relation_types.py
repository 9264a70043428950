"""Typed relations: what a constraint description means, with numeric parameters.

Every relation is a frozen dataclass over :class:`~geomanip.program.ir.GeometricRef` s and
SI numbers (metres, radians). ``describe()`` prints canonical words that
:func:`geomanip.constraints.relations.parse_description` reads back as an equal relation.

Directions are the paper's: +x right, +y front, +z up.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from geomanip.constraints.units import Band, BandKind
from geomanip.geometry.features import Side
from geomanip.program.ir import GeometricRef


class AngleKind(enum.Enum):
    PARALLEL = "parallel"
    PERPENDICULAR = "perpendicular"


SIDE_WORDS: dict[Side, str] = {
    Side.TOP: "above",
    Side.BOTTOM: "below",
    Side.LEFT: "to the left of",
    Side.RIGHT: "to the right of",
    Side.FRONT: "in front of",
    Side.BACK: "behind",
}
"""The canonical phrase of each side ("A is <phrase> B")."""


def _band_words(band: Band) -> str:
    """A band without the leading "by": "around 0.2 m", "0.2 m", …"""
    text = band.describe()
    return text[3:] if text.startswith("by ") else text


@dataclass(frozen=True)
class Angular:
    """``a`` parallel / perpendicular to ``b``.

    A plane (geometry "plane", "surface", …) stands for its normal with the relation flipped:
    a direction *parallel to a plane* is perpendicular to its normal, and so on. ``b = None``
    is the world vertical (+z): "A is vertical" (PARALLEL), "A is horizontal"
    (PERPENDICULAR).
    """

    kind: AngleKind
    a: GeometricRef
    b: GeometricRef | None

    def describe(self, verb: str = "is") -> str:
        if self.b is None:
            word = "vertical" if self.kind is AngleKind.PARALLEL else "horizontal"
            return f"{self.a.text} {verb} {word}"
        return f"{self.a.text} {verb} {self.kind.value} to {self.b.text}"


@dataclass(frozen=True)
class Positional:
    """``a`` is (directly) on ``side`` of ``b``, offset along that side within ``band``.

    With ``u`` the side's unit vector and ``o = p_a − p_b``: the offset along the side is
    ``o · u``; "directly" also asks the rest ``o − (o·u) u`` to be zero; otherwise it is free.
    ``band = None``: no distance given, the offset must be at least
    :data:`~geomanip.constraints.position.MIN_SEPARATION_M`. ``b_initial``: ``b`` is ``a``'s
    own position at the stage start ("above its initial position by 20 cm").
    """

    a: GeometricRef
    b: GeometricRef
    side: Side
    band: Band | None
    directly: bool = False
    b_initial: bool = False

    def describe(self, verb: str = "is") -> str:
        d = "directly " if self.directly else ""
        other = "its initial position" if self.b_initial else self.b.text
        tail = f" {self.band.describe()}" if self.band is not None else ""
        return f"{self.a.text} {verb} {d}{SIDE_WORDS[self.side]} {other}{tail}"


@dataclass(frozen=True)
class Distance:
    """``‖p_a − p_b‖`` within ``band``; ``band = None`` keeps the stage-start distance."""

    a: GeometricRef
    b: GeometricRef
    band: Band | None

    def describe(self, verb: str = "is") -> str:
        tail = "unchanged" if self.band is None else _band_words(self.band)
        return f"the distance between {self.a.text} and {self.b.text} {verb} {tail}"


@dataclass(frozen=True)
class Colinear:
    """The point ``point`` lies on the line through ``line``'s anchor along its direction.

    ``band``: the signed offset along the line (robot directions, whose sign means
    something) or its absolute value (perceived axes, whose sign is only the sign rule) must
    lie in the band ("colinear with the normal of B by 10 cm"). ``None``: anywhere on the
    line (robot directions: ahead of the gripper, offset ≥ 0).
    """

    line: GeometricRef
    point: GeometricRef
    band: Band | None = None

    def describe(self, verb: str = "is") -> str:
        tail = f" {self.band.describe()}" if self.band is not None else ""
        return f"{self.line.text} {verb} colinear with {self.point.text}{tail}"


@dataclass(frozen=True)
class Coincide:
    """``a`` reaches ``b``: the points coincide (point–plane distance 0 when ``b`` is a plane)."""

    a: GeometricRef
    b: GeometricRef

    def describe(self, verb: str = "is") -> str:
        v = "reaches" if verb == "is" else f"{verb} at"
        return f"{self.a.text} {v} {self.b.text}"


@dataclass(frozen=True)
class Intersect:
    """``a`` intersects ``b`` (see :mod:`geomanip.constraints.position` for the cases)."""

    a: GeometricRef
    b: GeometricRef

    def describe(self, verb: str = "is") -> str:
        v = "intersects" if verb == "is" else f"{verb} intersecting"
        return f"{self.a.text} {v} {self.b.text}"


TOWARD_WORDS: dict[Side, str] = {
    Side.LEFT: "to the left", Side.RIGHT: "to the right", Side.BACK: "toward the robot",
    Side.FRONT: "away from the robot", Side.TOP: "upwards", Side.BOTTOM: "downwards",
}  # fmt: skip
"""The words a turn's world direction (:attr:`Rotate.toward`) is printed with."""


def _toward_words(toward: Side | None) -> str:
    return "" if toward is None else f" {TOWARD_WORDS[toward]}"


@dataclass(frozen=True)
class Rotate:
    """``a`` (its whole part, rigidly) turns about the line of ``axis`` by ``angle_rad``.

    The line and the part's start pose come from the stage-start clouds (t = −2). Positive
    angles are counter-clockwise about the axis direction (right-hand rule); "clockwise"
    negates.

    ``toward``: a world direction the description gives the turn ("by 90 degrees to the
    left", "toward the robot", "upwards"): the way the subject's point sets off, which chooses
    the sense at compile time (the start tangent ``sign(θ) u × (p − c)`` should point that
    way); ``None`` when the text says none (then the sign of ``angle_rad`` alone, with
    "clockwise" negating).
    """

    a: GeometricRef
    axis: GeometricRef
    angle_rad: float
    toward: Side | None = None

    def describe(self, verb: str = "is") -> str:
        v = "rotates" if verb == "is" else f"{verb} rotating"
        return f"{self.a.text} {v} around {self.axis.text} by {self.angle_rad!r} rad{_toward_words(self.toward)}"


@dataclass(frozen=True)
class Orbit:
    """``a`` (its part, orientation unchanged) orbits ``center`` by ``angle_rad``.

    The orbit axis is ``center``'s direction when it names one (an axis, a normal), else the
    world vertical, through ``center``'s point at the stage start. ``toward``: as
    :attr:`Rotate.toward`.
    """

    a: GeometricRef
    center: GeometricRef
    angle_rad: float
    toward: Side | None = None

    def describe(self, verb: str = "is") -> str:
        v = "orbits" if verb == "is" else f"{verb} orbiting"
        return f"{self.a.text} {v} {self.center.text} by {self.angle_rad!r} rad{_toward_words(self.toward)}"


@dataclass(frozen=True)
class Move:
    """``a`` moves towards (``toward``) or away from ``b`` by ``band``, from its start position.

    The direction ``u`` is from ``a``'s stage-start point to ``b``'s (negated for away); the
    displacement ``p_a − p_a0`` must have ``· u`` within ``band`` and no sideways part.
    ``band = None``: towards means reach ``b``; away means by at least
    :data:`~geomanip.constraints.motion.DEFAULT_AWAY_M`.
    """

    a: GeometricRef
    b: GeometricRef
    toward: bool
    band: Band | None

    def describe(self, verb: str = "is") -> str:
        how = "towards" if self.toward else "away from"
        tail = f" {self.band.describe()}" if self.band is not None else ""
        v = "moves" if verb == "is" else f"{verb} moving"
        return f"{self.a.text} {v} {how} {self.b.text}{tail}"


@dataclass(frozen=True)
class Contact:
    """``a`` touches ``b``: its point within
    :data:`~geomanip.constraints.region.CONTACT_TOLERANCE_M` of ``b``'s surface (the surface of
    its robust box; a plane ``b`` means lying on the plane, as :class:`Coincide`).

    ``on_top`` ("A rests on B"): ``a`` over ``b``'s top face and at most
    :data:`~geomanip.constraints.region.REST_HEIGHT_M` above it.
    """

    a: GeometricRef
    b: GeometricRef
    on_top: bool = False

    def describe(self, verb: str = "is") -> str:
        if self.on_top:
            return f"{self.a.text} {verb} resting on {self.b.text}"
        return f"{self.a.text} {verb} in contact with {self.b.text}"


@dataclass(frozen=True)
class Inside:
    """``a``'s point inside ``b``'s region: the disk of an opening / ring / rim / hoop (within
    its radius, near its plane), else ``b``'s robust axis-aligned box
    (:mod:`geomanip.constraints.region`)."""

    a: GeometricRef
    b: GeometricRef

    def describe(self, verb: str = "is") -> str:
        return f"{self.a.text} {verb} inside {self.b.text}"


@dataclass(frozen=True)
class Clearance:
    """``a``'s point at least ``clearance_m`` outside ``b`` (its robust box; a plane: on the
    free side of it) — "A avoids collision with B", "A does not touch B"."""

    a: GeometricRef
    b: GeometricRef
    clearance_m: float

    def describe(self, verb: str = "is") -> str:
        return f"{self.a.text} {verb} clear of {self.b.text} by at least {self.clearance_m!r} m"


class AlignAxis(enum.Enum):
    """The direction of the line through two aligned points."""

    X = "x"
    Y = "y"
    Z = "z"
    LEVEL = "level"
    """The line is horizontal: the two points are at the same height."""


@dataclass(frozen=True)
class Aligned:
    """Two points aligned: the line through ``a`` and ``b`` runs along ``axis`` (Z: ``a``
    directly above or below ``b``, the horizontal offset zero — the default, gravity's line;
    X / Y: offsets across that axis zero; LEVEL: the same height)."""

    a: GeometricRef
    b: GeometricRef
    axis: AlignAxis = AlignAxis.Z

    def describe(self, verb: str = "is") -> str:
        if self.axis is AlignAxis.LEVEL:
            return f"{self.a.text} {verb} level with {self.b.text}"
        if self.axis is AlignAxis.Z:
            return f"{self.a.text} {verb} vertically aligned with {self.b.text}"
        return f"{self.a.text} {verb} aligned with {self.b.text} along the {self.axis.value} axis"


@dataclass(frozen=True)
class Press:
    """``a`` presses (pushes) ``b`` by ``band``: ``a`` moves from its stage-start point ``a₀``
    towards ``b``'s ``b₀`` and on past it, ``(p_a − a₀) · u ∈ ‖b₀ − a₀‖ + band`` with
    ``u = (b₀ − a₀)/‖b₀ − a₀‖`` (the gripper's approach axis when the two coincide), no
    sideways drift."""

    a: GeometricRef
    b: GeometricRef
    band: Band

    def describe(self, verb: str = "is") -> str:
        v = "presses" if verb == "is" else f"{verb} pressing"
        return f"{self.a.text} {v} {self.b.text} {self.band.describe()}"


@dataclass(frozen=True)
class Return:
    """``a`` returns to its initial position: its point coincides with where it was at the
    stage start (t = −2) — for the robot, the episode's home pose when the compiler is given
    one."""

    a: GeometricRef

    def describe(self, verb: str = "is") -> str:
        if verb == "is":
            return f"{self.a.text} returns to its initial position"
        return f"{self.a.text} {verb} at its initial position"


@dataclass(frozen=True)
class Remains:
    """The path form ("A remains parallel to B"): ``inner`` holds all along the stage."""

    inner: Relation

    def describe(self, verb: str = "remains") -> str:
        return self.inner.describe("remains")


Relation = (
    Angular | Positional | Distance | Colinear | Coincide | Intersect | Rotate | Orbit | Move
    | Contact | Inside | Clearance | Aligned | Press | Return | Remains
)
"""Any typed relation."""


def relation_refs(rel: Relation) -> tuple[GeometricRef, ...]:
    """The references a relation uses, in order."""
    if isinstance(rel, Remains):
        return relation_refs(rel.inner)
    if isinstance(rel, Angular):
        return (rel.a,) if rel.b is None else (rel.a, rel.b)
    if isinstance(rel, Colinear):
        return (rel.line, rel.point)
    if isinstance(rel, Rotate):
        return (rel.a, rel.axis)
    if isinstance(rel, Orbit):
        return (rel.a, rel.center)
    if isinstance(rel, Positional) and rel.b_initial:
        return (rel.a,)
    if isinstance(rel, Return):
        return (rel.a,)
    return (rel.a, rel.b)


def unwrap(rel: Relation) -> Relation:
    """The relation inside any :class:`Remains`."""
    while isinstance(rel, Remains):
        rel = rel.inner
    return rel


__all__ = [
    "AlignAxis",
    "Aligned",
    "AngleKind",
    "Angular",
    "Band",
    "BandKind",
    "Clearance",
    "Coincide",
    "Colinear",
    "Contact",
    "Distance",
    "Inside",
    "Intersect",
    "Move",
    "Orbit",
    "Positional",
    "Press",
    "Relation",
    "Remains",
    "Return",
    "Rotate",
    "SIDE_WORDS",
    "relation_refs",
    "unwrap",
]
