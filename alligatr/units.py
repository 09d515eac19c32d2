"""Physical quantities as mission files write them (``150 ft``, ``2 m/s``, ``70 deg``).

A quantity is converted to SI once, when the mission is loaded: metres, seconds, radians,
metres/second, hertz. A :class:`Dimension` is a vector of exponents of length, time and angle,
so the guard language can check that ``focus.speed < 0.2 m/s`` compares like with like and
that a length divided by a time is a speed.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

# Defined with the other errors; importable from here, beside parse_quantity that raises it.
from alligatr.errors import UnitError as UnitError


@dataclass(frozen=True)
class Dimension:
    """Exponents of length, time and angle.

    Angles count as a dimension of their own so that ``70 deg`` can never be compared with a
    length, although SI treats the radian as 1.
    """

    length: int = 0
    time: int = 0
    angle: int = 0

    def __mul__(self, other: Dimension) -> Dimension:
        return Dimension(
            self.length + other.length, self.time + other.time, self.angle + other.angle
        )

    def __truediv__(self, other: Dimension) -> Dimension:
        return Dimension(
            self.length - other.length, self.time - other.time, self.angle - other.angle
        )

    @property
    def name(self) -> str:
        """A reader's name for the dimension: ``length``, ``speed``, ``length^2/time`` ..."""
        known = _DIMENSION_NAMES.get(self)
        if known:
            return known
        parts_up: list[str] = []
        parts_down: list[str] = []
        for label, exp in (("length", self.length), ("angle", self.angle), ("time", self.time)):
            if exp:
                text = label if abs(exp) == 1 else f"{label}^{abs(exp)}"
                (parts_up if exp > 0 else parts_down).append(text)
        up = "*".join(parts_up) or "1"
        return up + ("/" + "/".join(parts_down) if parts_down else "")

    @property
    def si_unit(self) -> str:
        """The SI unit alligatr uses internally for this dimension (``m``, ``s``, ``m/s``)."""
        return _SI_UNITS.get(self, self.name)


NUMBER = Dimension()
LENGTH = Dimension(length=1)
TIME = Dimension(time=1)
ANGLE = Dimension(angle=1)
SPEED = Dimension(length=1, time=-1)
ACCELERATION = Dimension(length=1, time=-2)
FREQUENCY = Dimension(time=-1)
ANGULAR_RATE = Dimension(angle=1, time=-1)

_DIMENSION_NAMES = {
    NUMBER: "number",
    LENGTH: "length",
    TIME: "time",
    ANGLE: "angle",
    SPEED: "speed",
    ACCELERATION: "acceleration",
    FREQUENCY: "frequency",
    ANGULAR_RATE: "angular rate",
}
_SI_UNITS = {
    NUMBER: "",
    LENGTH: "m",
    TIME: "s",
    ANGLE: "rad",
    SPEED: "m/s",
    ACCELERATION: "m/s^2",
    FREQUENCY: "Hz",
    ANGULAR_RATE: "rad/s",
}
DIMENSIONS_BY_NAME = {name: dim for dim, name in _DIMENSION_NAMES.items()}

_FT = 0.3048
# unit -> (factor to SI, dimension). "in" is left out on purpose: in a guard it would read as
# Python's membership operator. Write "inch".
UNITS: dict[str, tuple[float, Dimension]] = {
    "m": (1.0, LENGTH),
    "cm": (0.01, LENGTH),
    "mm": (0.001, LENGTH),
    "km": (1000.0, LENGTH),
    "ft": (_FT, LENGTH),
    "inch": (0.0254, LENGTH),
    "yd": (3 * _FT, LENGTH),
    "s": (1.0, TIME),
    "ms": (0.001, TIME),
    "min": (60.0, TIME),
    "h": (3600.0, TIME),
    "deg": (math.pi / 180.0, ANGLE),
    "rad": (1.0, ANGLE),
    "m/s": (1.0, SPEED),
    "ft/s": (_FT, SPEED),
    "km/h": (1000.0 / 3600.0, SPEED),
    "mph": (1609.344 / 3600.0, SPEED),
    "kn": (1852.0 / 3600.0, SPEED),
    "m/s^2": (1.0, ACCELERATION),
    "m/s²": (1.0, ACCELERATION),
    "ft/s^2": (_FT, ACCELERATION),
    "Hz": (1.0, FREQUENCY),
    "deg/s": (math.pi / 180.0, ANGULAR_RATE),
    "rad/s": (1.0, ANGULAR_RATE),
}

# The largest magnitude a mission may write, in any unit: far beyond any field, flight or
# timer, and small enough that arithmetic on it stays exact and finite.
MAX_MAGNITUDE = 1e9

# Longest units first, so that "m/s" wins over "m" and "min" over "m".
_UNIT_ALTERNATION = "|".join(re.escape(u) for u in sorted(UNITS, key=len, reverse=True))
NUMBER_PATTERN = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_QUANTITY_RE = re.compile(rf"^\s*({NUMBER_PATTERN})\s*(\S.*?)?\s*$")
# Used by the guard language: a number followed by a unit, not part of a longer word.
UNIT_AFTER_NUMBER_RE = re.compile(rf"\s*({_UNIT_ALTERNATION})(?![\w/^²])")


@dataclass(frozen=True)
class Quantity:
    """A value in SI units with its dimension."""

    value: float
    dimension: Dimension


def units_for(dimension: Dimension) -> list[str]:
    """The units a mission may use for ``dimension``, in table order."""
    return [u for u, (_, d) in UNITS.items() if d == dimension]


def example_for(dimension: Dimension) -> str:
    """A short list of units for a hint, such as ``ft, m``."""
    units = units_for(dimension)
    preferred = [u for u in ("ft", "m", "s", "min", "m/s", "deg", "Hz", "deg/s") if u in units]
    return ", ".join(preferred or units[:3])


def parse_quantity(text: str, expected: Dimension | None = None) -> Quantity:
    """Read ``text`` such as ``"150 ft"`` into SI.

    Args:
        text: A number and a unit, separated by optional space.
        expected: The dimension the caller needs; a number without a unit is allowed only for
            :data:`NUMBER`.

    Raises:
        UnitError: The text is not a number with a known unit of the expected dimension.
    """
    match = _QUANTITY_RE.match(text)
    want = f"a {expected.name}" if expected is not None else "a quantity"
    if not match:
        example = f"30 {units_for(expected)[0]}" if expected and units_for(expected) else "30 ft"
        raise UnitError(f"{text!r} is not {want}", f"write a number and a unit, such as {example}")
    number_text, unit = match.group(1), match.group(2)
    value = float(number_text)
    if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
        raise UnitError(
            f"{number_text} is too large", f"magnitudes up to {MAX_MAGNITUDE:g} are allowed"
        )
    if unit is None:
        if expected is None or expected == NUMBER:
            return Quantity(value, NUMBER)
        raise UnitError(
            f"{text.strip()!r} has no unit; {want} needs one",
            f"write {number_text} {units_for(expected)[0] if units_for(expected) else ''}"
            f" (units: {example_for(expected)})".replace("  ", " "),
        )
    if unit not in UNITS:
        close = close_unit(unit)
        hint = f"did you mean '{close}'?" if close else "units: " + ", ".join(UNITS)
        raise UnitError(f"unknown unit {unit!r}", hint)
    factor, dimension = UNITS[unit]
    if expected is not None and dimension != expected:
        raise UnitError(
            f"{text.strip()!r} is a {dimension.name}, not {want}",
            f"use a unit of {expected.name}: {example_for(expected)}",
        )
    return Quantity(value * factor, dimension)


def close_unit(unit: str) -> str | None:
    """The unit a misspelt ``unit`` most likely means (``feet`` -> ``ft``), or None."""
    import difflib

    lowered = {u.lower(): u for u in UNITS}
    if unit.lower() in lowered:
        return lowered[unit.lower()]
    aliases = {
        "feet": "ft", "foot": "ft", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
        "sec": "s", "secs": "s", "second": "s", "seconds": "s", "minute": "min",
        "minutes": "min", "mins": "min", "degrees": "deg", "degree": "deg", "hz": "Hz",
        "mps": "m/s", "fps": "ft/s", "in": "inch", "inches": "inch", "hour": "h", "hours": "h",
    }
    if unit in aliases:
        return aliases[unit]
    found = difflib.get_close_matches(unit, list(UNITS), n=1, cutoff=0.6)
    return found[0] if found else None


def format_quantity(value_si: float, dimension: Dimension) -> str:
    """``value_si`` in alligatr's SI unit for the dimension: ``9.144 m``.

    Lengths also show feet and angles degrees, as mission files often use them:
    ``24.384 m (80 ft)``, ``1.5708 rad (90 deg)``.
    """
    unit = dimension.si_unit
    text = f"{value_si:.6g} {unit}".strip()
    if dimension == LENGTH and value_si != 0:
        text += f" ({value_si / _FT:.4g} ft)"
    elif dimension == ANGLE and value_si != 0:
        text += f" ({math.degrees(value_si):.4g} deg)"
    elif dimension == TIME and abs(value_si) >= 120:
        text += f" ({value_si / 60:.4g} min)"
    return text
