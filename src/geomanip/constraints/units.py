"""Quantities in constraint descriptions: lengths and angles with their units, and bands.

Units (case-insensitive, with the typos models write):

* length — ``m``/``meter(s)``/``metre(s)``, ``cm``/``centimeter(s)``/``centimetre(s)``/
  any word starting ``centi``, ``mm``/``millimeter(s)``/any word starting ``milli``;
* angle — ``deg``/``degree(s)``/``degress``/any word starting ``deg``/``°``, ``rad``/
  ``radian(s)``.

A **bare length** (no unit) is read as metres when it is below 1 (``"by 0.1"`` = 10 cm) and
is refused otherwise (``"by 10"`` is almost surely centimetres, but guessing silently moves a
robot by a factor of 100). A **bare angle** is read as degrees: angles in task text are
degrees in practice and a radian angle is always written with its unit.

A :class:`Band` is the admissible range ``[low, high]`` of a length or an angle, with how it
was written (``kind``) so that it can be printed back:

* exactly ``d`` ("by 10 cm", "10 cm") → ``[d, d]``;
* around ``d`` ("around/about/approximately/roughly 20 cm") →
  ``[d − h, d + h]`` with ``h = max(AROUND_FRACTION · d, AROUND_MIN_M)`` for lengths and
  ``h = max(AROUND_FRACTION · d, AROUND_MIN_RAD)`` for angles;
* more than ``d`` ("more than / at least / over / farther than") → ``[d, ∞)``;
* less than ``d`` ("less than / at most / within / no more than / under") → ``[0, d]``;
* between ``d1`` and ``d2`` ("between 10 and 20 cm", "10 cm to 20 cm", "10-20 cm").

Number words before a unit ("by ten centimeters", "ninety degrees") are read as digits
(:func:`words_to_digits`, applied when a description is normalised).
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass

from geomanip.errors import RelationError

AROUND_FRACTION = 0.1
"""Half-width of an "around d" band as a fraction of d."""
AROUND_MIN_M = 0.01
"""Smallest half-width of an "around d" length band (1 cm)."""
AROUND_MIN_RAD = math.radians(2.0)
"""Smallest half-width of an "around θ" angle band (2°)."""


class Dimension(enum.Enum):
    LENGTH = "length"
    ANGLE = "angle"


class BandKind(enum.Enum):
    EXACTLY = "exactly"
    AROUND = "around"
    MORE_THAN = "more than"
    LESS_THAN = "less than"
    BETWEEN = "between"


@dataclass(frozen=True)
class Band:
    """An admissible range of a length (metres) or an angle (radians).

    Attributes:
        kind: how it was written.
        low: lower end (0 for LESS_THAN).
        high: upper end (``math.inf`` for MORE_THAN).
        nominal: the number as written in SI units (the centre of AROUND, d of EXACTLY,
            MORE_THAN, LESS_THAN; the lower end for BETWEEN).
        dimension: length or angle.
    """

    kind: BandKind
    low: float
    high: float
    nominal: float
    dimension: Dimension = Dimension.LENGTH

    @staticmethod
    def exactly(d: float, dimension: Dimension = Dimension.LENGTH) -> Band:
        return Band(BandKind.EXACTLY, d, d, d, dimension)

    @staticmethod
    def around(d: float, dimension: Dimension = Dimension.LENGTH) -> Band:
        floor = AROUND_MIN_M if dimension is Dimension.LENGTH else AROUND_MIN_RAD
        h = max(AROUND_FRACTION * abs(d), floor)
        return Band(BandKind.AROUND, d - h, d + h, d, dimension)

    @staticmethod
    def more_than(d: float, dimension: Dimension = Dimension.LENGTH) -> Band:
        return Band(BandKind.MORE_THAN, d, math.inf, d, dimension)

    @staticmethod
    def less_than(d: float, dimension: Dimension = Dimension.LENGTH) -> Band:
        return Band(BandKind.LESS_THAN, 0.0, d, d, dimension)

    @staticmethod
    def between(a: float, b: float, dimension: Dimension = Dimension.LENGTH) -> Band:
        lo, hi = min(a, b), max(a, b)
        return Band(BandKind.BETWEEN, lo, hi, lo, dimension)

    @property
    def is_exact(self) -> bool:
        return self.low == self.high

    def contains(self, value: float) -> bool:
        return self.low <= value <= self.high

    def describe(self) -> str:
        """Canonical words, parseable back to an equal band (SI units, shortest repr)."""
        unit = "m" if self.dimension is Dimension.LENGTH else "rad"
        if self.kind is BandKind.EXACTLY:
            return f"by {self.nominal!r} {unit}"
        if self.kind is BandKind.AROUND:
            return f"by around {self.nominal!r} {unit}"
        if self.kind is BandKind.MORE_THAN:
            return f"by more than {self.nominal!r} {unit}"
        if self.kind is BandKind.LESS_THAN:
            return f"by less than {self.nominal!r} {unit}"
        return f"by between {self.low!r} and {self.high!r} {unit}"


# --------------------------------------------------------------------------- units

_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)"
_UNIT = r"(?:°|[a-z]+)"
_LENGTH_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def unit_scale(unit: str) -> tuple[Dimension, float] | None:
    """``(dimension, factor to SI)`` of a unit word, ``None`` when it is not a unit."""
    u = unit.lower().strip().rstrip(".")
    if u in _LENGTH_SCALE:
        return Dimension.LENGTH, _LENGTH_SCALE[u]
    if u in ("cms",):
        return Dimension.LENGTH, 0.01
    if u == "°" or u.startswith("deg"):
        return Dimension.ANGLE, math.pi / 180.0
    if u in ("rad", "rads") or u.startswith("radian"):
        return Dimension.ANGLE, 1.0
    if u.startswith("centi") or u.startswith("centm"):
        return Dimension.LENGTH, 0.01
    if u.startswith("milli"):
        return Dimension.LENGTH, 0.001
    if u.startswith("met") or u.startswith("mtr"):
        return Dimension.LENGTH, 1.0
    return None


def to_si(value: float, unit: str | None, expected: Dimension | None = None) -> tuple[float, Dimension]:
    """``value`` in metres or radians. ``unit`` None means a bare number (see module doc)."""
    if unit is None:
        if expected is Dimension.ANGLE:
            return math.radians(value), Dimension.ANGLE
        if abs(value) < 1.0:
            return value, Dimension.LENGTH
        raise RelationError(
            f"the number {value:g} has no unit; write it with one, e.g. '{value:g} cm' or "
            f"'{value:g} mm' (bare numbers are read as metres only when below 1)"
        )
    found = unit_scale(unit)
    if found is None:
        raise RelationError(
            f"unknown unit {unit!r}; use m, cm, mm, meters, centimeters, millimeters, "
            "degrees, deg, °, radians or rad"
        )
    dim, scale = found
    if expected is not None and dim is not expected:
        raise RelationError(f"expected a {expected.value} but got {value:g} {unit} (a {dim.value})")
    return value * scale, dim


@dataclass(frozen=True)
class Quantity:
    """A band found in a text and the span it covered (to cut it out)."""

    band: Band
    start: int
    end: int


_AROUND = r"(?:around|about|approximately|approx\.?|roughly|nearly|~)"
_MORE = r"(?:more than|greater than|larger than|at least|over|farther than|further than|no less than)"
_LESS = r"(?:less than|at most|within|under|no more than|smaller than|closer than)"
_U = rf"(?:\s*({_UNIT}))"
_BY = r"(?:(?:by|of|at a distance of|at)\s+)?"

_PATTERNS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("between", re.compile(rf"{_BY}between\s+({_NUM}){_U}?\s+and\s+({_NUM}){_U}?")),
    ("range", re.compile(rf"{_BY}(?:from\s+)?({_NUM}){_U}?\s*(?:to|-|–)\s*({_NUM}){_U}?")),
    ("around", re.compile(rf"{_BY}{_AROUND}\s*({_NUM}){_U}?")),
    ("more", re.compile(rf"{_BY}{_MORE}\s+({_NUM}){_U}?")),
    ("less", re.compile(rf"{_BY}{_LESS}\s+({_NUM}){_U}?")),
    ("exact", re.compile(rf"{_BY}(?:exactly\s+)?({_NUM}){_U}?")),
)


def _unit_or_none(u: str | None) -> str | None:
    if u is None:
        return None
    return u if unit_scale(u) is not None else None


def find_quantity(text: str, expected: Dimension | None = None) -> Quantity | None:
    """The first length/angle band in ``text`` (lower-case), or ``None``.

    Only numbers count: a unit without a number is ignored. A trailing word that is not a
    unit is not swallowed ("by 10 cm above" keeps "above").
    """
    found: list[tuple[int, int, Quantity | RelationError]] = []
    for order, (name, pat) in enumerate(_PATTERNS):
        for m in pat.finditer(text):
            if m.start() > 0 and (text[m.start() - 1].isalnum() or text[m.start() - 1] == "."):
                continue
            try:
                q = _quantity_from_match(name, m, expected)
            except RelationError as exc:
                # Only an error if no earlier-starting (or same-start, earlier-listed) pattern
                # reads the text: "by 2 to 5 cm" is a range, not a bare "by 2".
                found.append((m.start(), order, exc))
                break
            if q is None:
                continue
            found.append((q.start, order, q))
            break
    if not found:
        return None
    _, _, first = min(found, key=lambda f: (f[0], f[1]))
    if isinstance(first, RelationError):
        raise first
    return first


def _quantity_from_match(
    name: str, m: re.Match[str], expected: Dimension | None
) -> Quantity | None:
    g = m.groups()
    if name in ("between", "range"):
        u1, u2 = _unit_or_none(g[1]), _unit_or_none(g[3])
        if name == "range" and u1 is None and u2 is None:
            return None  # "1 to 2" without units is not a quantity we trust
        unit = u2 or u1
        a, dim = to_si(float(g[0]), u1 or unit, expected)
        b, _ = to_si(float(g[2]), unit, dim)
        end = m.end() if g[3] is None or u2 is not None else m.start(4) - 1
        return Quantity(Band.between(a, b, dim), m.start(), end)
    unit = _unit_or_none(g[1])
    if (
        name == "exact"
        and unit is None
        and expected is not Dimension.ANGLE
        and not m.group(0).startswith(("by", "of", "at"))
    ):
        # A bare number after "by" is a (metre) length; any other bare number is not ours.
        return None
    value, dim = to_si(float(g[0]), unit, expected)
    end = m.end() if g[1] is None or unit is not None else m.start(2) - 1
    band = {
        "around": Band.around,
        "more": Band.more_than,
        "less": Band.less_than,
        "exact": Band.exactly,
    }[name](value, dim)
    return Quantity(band, m.start(), end)


_SMALL = {
    "zero": 0, "one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7,
    "eight": 8, "nine": 9, "ten": 10, "eleven": 11, "twelve": 12, "thirteen": 13,
    "fourteen": 14, "fifteen": 15, "sixteen": 16, "seventeen": 17, "eighteen": 18,
    "nineteen": 19, "twenty": 20, "thirty": 30, "forty": 40, "fifty": 50, "sixty": 60,
    "seventy": 70, "eighty": 80, "ninety": 90,
}  # fmt: skip
_NUMBER_WORD = r"(?:zero|one|two|three|four|five|six|seven|eight|nine|ten|eleven|twelve|thirteen|fourteen|" \
    r"fifteen|sixteen|seventeen|eighteen|nineteen|twenty|thirty|forty|fifty|sixty|seventy|eighty|" \
    r"ninety|hundred)"
_WORDED = re.compile(
    rf"\b(?P<num>(?:a\s+)?{_NUMBER_WORD}(?:(?:\s+and)?[\s-]+{_NUMBER_WORD})*)"
    r"(?P<tail>\s+(?:centimet|centim|cm\b|millimet|mm\b|met|m\b|deg|°|rad))"
)


def _worded_value(words: str) -> int:
    total = 0
    for w in re.split(r"[\s-]+", words):
        if w in ("a", "and", ""):
            continue
        if w == "hundred":
            total = (total or 1) * 100
        else:
            total += _SMALL[w]
    return total


def words_to_digits(text: str) -> str:
    """Number words before a unit written as digits: "by ten centimeters" → "by 10
    centimeters", "ninety degrees" → "90 degrees", "twenty-five cm" → "25 cm" (0 … 999).
    Number words not followed by a unit ("one of the handles") are left alone."""
    return _WORDED.sub(lambda m: f"{_worded_value(m.group('num'))}{m.group('tail')}", text)


def parse_band(text: str, expected: Dimension | None = None) -> Band:
    """The band written in ``text`` ("around 20 cm", "30 degrees"); RelationError if none."""
    q = find_quantity(" ".join(text.lower().split()), expected)
    if q is None:
        raise RelationError(
            f"no quantity in {text!r}; write a number with a unit, e.g. 'by 10 cm', "
            "'around 20 centimeters', 'more than 5 cm', 'between 10 and 20 cm', '30 degrees'"
        )
    return q.band
