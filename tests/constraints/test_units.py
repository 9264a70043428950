"""Quantities: units, typos, bands, bare numbers."""

from __future__ import annotations

import math

import pytest

from geomanip.constraints.units import (
    AROUND_MIN_M,
    Band,
    BandKind,
    Dimension,
    find_quantity,
    parse_band,
    to_si,
)
from geomanip.errors import RelationError


@pytest.mark.parametrize(
    ("text", "metres"),
    [
        ("by 10 cm", 0.10),
        ("by 10cm", 0.10),
        ("by 10 centimeters", 0.10),
        ("by 10 centimetres", 0.10),
        ("by 10 centimers", 0.10),
        ("by 25 mm", 0.025),
        ("by 0.3 m", 0.3),
        ("by 2 meters", 2.0),
        ("by 0.1", 0.1),
    ],
)
def test_lengths_to_metres(text, metres) -> None:
    band = parse_band(text)
    assert band.kind is BandKind.EXACTLY
    assert band.low == pytest.approx(metres) and band.high == pytest.approx(metres)


@pytest.mark.parametrize(
    ("text", "rad"),
    [
        ("by 30 degrees", math.radians(30)),
        ("by 30 degress", math.radians(30)),
        ("by 30 deg", math.radians(30)),
        ("by 60°", math.radians(60)),
        ("by 0.5 rad", 0.5),
        ("by 1 radian", 1.0),
        ("by 45", math.radians(45)),
    ],
)
def test_angles_to_radians(text, rad) -> None:
    assert parse_band(text, Dimension.ANGLE).nominal == pytest.approx(rad)


def test_band_kinds() -> None:
    assert parse_band("around 20 centimeters") == Band.around(0.2)
    b = parse_band("around 20 cm")
    assert b.low == pytest.approx(0.18) and b.high == pytest.approx(0.22)
    small = parse_band("about 2 cm")
    assert small.high - small.nominal == pytest.approx(AROUND_MIN_M)
    assert parse_band("more than 25 centimeters") == Band.more_than(0.25)
    assert parse_band("at least 5 cm").high == math.inf
    assert parse_band("less than 3 cm") == Band.less_than(0.03)
    assert parse_band("between 10 and 20 cm") == Band.between(0.1, 0.2)
    assert parse_band("10 cm to 20 cm") == Band.between(0.1, 0.2)
    assert parse_band("10 to 20 cm") == Band.between(0.1, 0.2)


def test_band_contains() -> None:
    b = Band.between(0.1, 0.2)
    assert b.contains(0.15) and not b.contains(0.25)


@pytest.mark.parametrize(
    "band",
    [Band.exactly(0.1), Band.around(0.2), Band.more_than(0.05), Band.less_than(0.3), Band.between(0.1, 0.2)],
)
def test_describe_parses_back(band) -> None:
    """parse ∘ describe is the identity on bands."""
    assert parse_band(band.describe()) == band


def test_bare_length_of_one_or_more_is_refused() -> None:
    with pytest.raises(RelationError, match="no unit"):
        parse_band("by 10")


def test_unknown_unit_and_wrong_dimension() -> None:
    with pytest.raises(RelationError, match="unknown unit"):
        to_si(3.0, "furlongs")
    with pytest.raises(RelationError, match="expected a angle"):
        to_si(3.0, "cm", Dimension.ANGLE)


def test_no_quantity() -> None:
    assert find_quantity("the center of the body of the cup") is None
    with pytest.raises(RelationError, match="no quantity"):
        parse_band("somewhat above")


def test_a_number_in_scientific_notation_is_read_whole() -> None:
    """ "9.13e-05 rad" is 9.13e-05 rad, not 5 (the exponent is part of the number)."""
    from geomanip.constraints.relations import parse_description

    rel = parse_description(
        "the center of the handle of the teapot rotates around the axis of the handle of the "
        "teapot by 9.129969051440359e-05 rad"
    )
    assert abs(rel.angle_rad - 9.129969051440359e-05) < 1e-15  # type: ignore[attr-defined]


_ONES = (
    "zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
    "twelve", "thirteen", "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen",
)  # fmt: skip
_TENS = {2: "twenty", 3: "thirty", 4: "forty", 5: "fifty", 6: "sixty", 7: "seventy", 8: "eighty", 9: "ninety"}


def _english(n: int, sep: str) -> str:
    if n < 20:
        return _ONES[n]
    if n < 100:
        t, o = divmod(n, 10)
        return _TENS[t] + (f"{sep}{_ONES[o]}" if o else "")
    h, rest = divmod(n, 100)
    return f"{_ONES[h]} hundred" + (f" and {_english(rest, sep)}" if rest else "")


from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from geomanip.constraints.units import words_to_digits  # noqa: E402


@given(st.integers(0, 999), st.sampled_from([" ", "-"]), st.sampled_from(["cm", "centimeters", "mm", "degrees"]))
def test_number_words_before_a_unit_are_read_as_digits(n: int, sep: str, unit: str) -> None:
    """ "by <n in words> <unit>" reads as "by <n> <unit>" for every n in 0 … 999."""
    assert words_to_digits(f"by {_english(n, sep)} {unit}") == f"by {n} {unit}"


def test_number_words_without_a_unit_are_left_alone() -> None:
    text = "one of the two handles of the door"
    assert words_to_digits(text) == text
