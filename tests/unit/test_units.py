import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from alligatr.units import (
    ANGLE,
    LENGTH,
    NUMBER,
    SPEED,
    TIME,
    UNITS,
    Dimension,
    UnitError,
    parse_quantity,
)


@pytest.mark.parametrize(
    ("text", "value", "dimension"),
    [
        ("150 ft", 45.72, LENGTH),
        ("30ft", 9.144, LENGTH),
        ("60 s", 60.0, TIME),
        ("1 min", 60.0, TIME),
        ("2 m/s", 2.0, SPEED),
        ("70 deg", math.radians(70), ANGLE),
        ("-30 ft", -9.144, LENGTH),
        ("1.5e2 m", 150.0, LENGTH),
        ("3", 3.0, NUMBER),
    ],
)
def test_quantities_convert_to_si(text, value, dimension):
    q = parse_quantity(text)
    assert q.value == pytest.approx(value)
    assert q.dimension == dimension


def test_a_minute_and_sixty_seconds_are_the_same_value():
    assert parse_quantity("1 min").value == parse_quantity("60 s").value


def test_a_bare_number_needs_a_unit_where_a_length_is_expected():
    with pytest.raises(UnitError, match="has no unit") as info:
        parse_quantity("30", LENGTH)
    assert "30 m" in info.value.hint


def test_a_time_is_not_a_length():
    with pytest.raises(UnitError, match="is a time, not a length") as info:
        parse_quantity("30 s", LENGTH)
    assert "ft" in info.value.hint


@pytest.mark.parametrize(("written", "suggested"), [("30 feet", "ft"), ("3 secs", "s"),
                                                    ("2 mps", "m/s"), ("30 FT", "ft"),
                                                    ("30 in", "inch")])
def test_an_unknown_unit_suggests_the_one_meant(written, suggested):
    with pytest.raises(UnitError, match="unknown unit") as info:
        parse_quantity(written)
    assert f"'{suggested}'" in info.value.hint


@pytest.mark.parametrize("text", ["1e10 m", "inf m", "nan s", "", "ft", "3 m m"])
def test_malformed_or_huge_quantities_are_refused(text):
    with pytest.raises(UnitError):
        parse_quantity(text)


def test_dimensions_multiply_and_divide():
    assert LENGTH / TIME == SPEED
    assert SPEED * TIME == LENGTH
    assert (LENGTH / TIME / TIME).name == "acceleration"
    assert Dimension(length=2).name == "length^2"


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), st.sampled_from(sorted(UNITS)))
def test_every_unit_parses_whatever_the_number(number, unit):
    q = parse_quantity(f"{number!r} {unit}")
    factor, dimension = UNITS[unit]
    assert q.dimension == dimension
    assert q.value == pytest.approx(number * factor)
