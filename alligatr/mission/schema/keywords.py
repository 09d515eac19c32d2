"""The quantity keywords: the validator that knows them, and how schemas write and tell them.

``x-quantity`` and its bounds are checked by the keyword functions of an extended Draft 2020-12
validator (:func:`validator_for`); :func:`quantity_property` writes them into a plugin's
schema, :func:`range_text` tells them in words for the reference pages.
"""

from __future__ import annotations

import json
import math
import operator
import re
from collections.abc import Callable, Iterator, Mapping
from functools import cache, lru_cache
from importlib import resources
from typing import Any

import jsonschema
from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError

from alligatr.errors import UnitError
from alligatr.units import DIMENSIONS_BY_NAME, format_quantity, parse_quantity

Schema = Mapping[str, Any]


def _quantity_keyword(
    validator: Any, dimension: str, instance: Any, schema: Schema
) -> Iterator[ValidationError]:
    dim = DIMENSIONS_BY_NAME[dimension]
    if isinstance(instance, bool) or not isinstance(instance, (str, int, float)):
        yield ValidationError(f"expected {_article(dim.name)} such as "
                              f"{_example(dimension)}, got {describe(instance)}",
                              validator="x-quantity")
        return
    try:
        parse_quantity(str(instance), dim)
    except UnitError as exc:
        err = ValidationError(exc.message, validator="x-quantity")
        err.hint = exc.hint  # type: ignore[attr-defined]
        yield err
        return


_BOUNDS: dict[str, tuple[str, Callable[[float, float], bool]]] = {
    "x-min": ("at least", operator.ge),
    "x-max": ("at most", operator.le),
    "x-exclusive-min": ("more than", operator.gt),
    "x-usual-min": ("less than", operator.ge),
    "x-usual-max": ("more than", operator.le),
}


def _bound_keyword(key: str) -> Any:
    words, holds = _BOUNDS[key]
    usual = key.startswith("x-usual")

    def check(validator: Any, bound: float, instance: Any, schema: Schema) -> Iterator[
            ValidationError]:
        if isinstance(instance, bool) or not isinstance(instance, (str, int, float)):
            return
        try:
            q = parse_quantity(str(instance))
        except UnitError:
            return  # x-quantity reports it
        if holds(q.value, bound):
            return
        if usual and not _within_hard_bounds(q.value, schema):
            return  # the error says it
        bound_text = format_quantity(bound, q.dimension)
        err = ValidationError(
            f"{str(instance).strip()} is {words} {bound_text}, which is unusual" if usual
            else f"{str(instance).strip()} must be {words} {bound_text}",
            validator="x-usual" if usual else "x-range")
        why = schema.get("x-usual-why", schema.get("x-why")) if usual else schema.get("x-why")
        err.hint = (f"{why}; " if why else "") + (  # type: ignore[attr-defined]
            "if this is what you mean, the warning can stay" if usual else "change the value")
        yield err
    return check


def _within_hard_bounds(value: float, schema: Schema) -> bool:
    return all(holds(value, schema[key]) for key, (_, holds) in _BOUNDS.items()
               if not key.startswith("x-usual") and isinstance(schema.get(key), (int, float)))


def _pattern_keyword(
    validator: Any, pattern: str, instance: Any, schema: Schema
) -> Iterator[ValidationError]:
    if validator.is_type(instance, "string") and not ecma_pattern(pattern).search(instance):
        yield ValidationError(f"{instance!r} does not match {pattern!r}", validator="pattern")


@lru_cache(maxsize=256)
def ecma_pattern(pattern: str) -> re.Pattern[str]:
    r"""``pattern`` as JSON Schema means it (ECMA 262), where ``$`` is the end of the text.

    Python's ``$`` also matches before a final line break, which let ``"rgv_b\n"`` pass as
    a name; each ``$`` outside a character class becomes ``\Z``.
    """
    out, in_class, i = [], False, 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "\\":
            out.append(pattern[i:i + 2])
            i += 2
            continue
        if ch == "[" and not in_class:
            # A ']' first in a class (after any '^') is one of its characters.
            first = i + 2 if pattern.startswith("^", i + 1) else i + 1
            end = first + 1 if pattern.startswith("]", first) else first
            out.append(pattern[i:end])
            in_class, i = True, end
            continue
        if ch == "]":
            in_class = False
        out.append("\\Z" if ch == "$" and not in_class else ch)
        i += 1
    return re.compile("".join(out))


def range_text(schema: Schema) -> str:
    """A quantity's bounds in words, for the reference pages; "" for a schema without any.

    ``"0.2 Hz to 100 Hz (usually from 1 Hz)"``; angles in degrees, as missions write them.
    """
    dimension = schema.get("x-quantity")
    dim = DIMENSIONS_BY_NAME.get(dimension) if isinstance(dimension, str) else None
    if dim is None:
        return ""

    def show(value: float) -> str:
        if dim.name in ("angle", "angular rate"):
            return f"{math.degrees(value):g} deg" + ("/s" if dim.name == "angular rate" else "")
        return f"{value:g} {dim.si_unit}".strip()

    def span(low: Any, high: Any, above: Any = None) -> str:
        if low is not None and high is not None:
            return f"{show(low)} to {show(high)}"
        if above is not None:
            return f"more than {show(above)}" + (f", up to {show(high)}" if high is not None
                                                 else "")
        if low is not None:
            return f"from {show(low)}"
        return f"up to {show(high)}" if high is not None else ""
    hard = span(schema.get("x-min"), schema.get("x-max"), schema.get("x-exclusive-min"))
    usual = span(schema.get("x-usual-min"), schema.get("x-usual-max"))
    if usual:
        return f"{hard} (usually {usual})" if hard else f"usually {usual}"
    return hard


def _example(dimension: str) -> str:
    return {"length": "30 ft", "time": "60 s", "speed": "2 m/s", "angle": "70 deg",
            "frequency": "30 Hz", "angular rate": "20 deg/s", "acceleration": "2 m/s^2",
            "number": "3"}.get(dimension, "1")


def _article(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def describe(value: Any) -> str:
    """A value in words, for a message: ``nothing``, ``a list``, ``the text 'x'``."""
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, str):
        return f"the text {value!r}"
    return f"the number {value}"


_Validator = jsonschema.validators.extend(  # type: ignore[no-untyped-call]
    Draft202012Validator,
    {
        "pattern": _pattern_keyword,
        "x-quantity": _quantity_keyword,
        **{key: _bound_keyword(key) for key in _BOUNDS},
    },
)


@cache
def mission_schema() -> Schema:
    """The published mission schema (``alligatr/mission/mission.schema.json``)."""
    text = resources.files("alligatr.mission").joinpath("mission.schema.json").read_text("utf-8")
    schema: Schema = json.loads(text)
    return schema


@lru_cache(maxsize=64)
def _validator_for(schema_json: str) -> Any:
    return _Validator(json.loads(schema_json))


def validator_for(schema: Schema) -> Any:
    """A cached validator for ``schema`` with the quantity keywords."""
    return _validator_for(json.dumps(schema, sort_keys=True))


def unknown_dimensions(schema: Any) -> list[str]:
    """The ``x-quantity`` values in ``schema`` that name no dimension, in order."""
    found: list[str] = []
    if isinstance(schema, Mapping):
        dim = schema.get("x-quantity")
        if dim is not None and (not isinstance(dim, str) or dim not in DIMENSIONS_BY_NAME):
            found.append(str(dim))
        for value in schema.values():
            found += unknown_dimensions(value)
    elif isinstance(schema, list):
        for value in schema:
            found += unknown_dimensions(value)
    return found


def check_schema(schema: Schema) -> str | None:
    """None if ``schema`` is a valid JSON Schema, else the problem (for plugin authors)."""
    try:
        Draft202012Validator.check_schema(schema)
    except jsonschema.SchemaError as exc:
        return exc.message
    except Exception as exc:  # a schema built from odd Python objects
        return str(exc)
    return None


def quantity_property(
    dimension: str,
    description: str,
    *,
    default: str | float | None = None,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    usual: tuple[float | None, float | None] = (None, None),
    why: str | None = None,
) -> dict[str, Any]:
    """A plugin schema's property for a quantity; bounds in SI, ``default`` as a mission writes it.

    ``above`` is an exclusive lower bound (``x-exclusive-min``), ``minimum`` and ``maximum``
    inclusive ones: errors. ``usual`` is the (low, high) range outside which the value draws a
    warning; ``why`` says where the bounds come from.
    """
    prop: dict[str, Any] = {"x-quantity": dimension, "description": description}
    for key, value in (("default", default), ("x-min", minimum), ("x-max", maximum),
                       ("x-exclusive-min", above), ("x-usual-min", usual[0]),
                       ("x-usual-max", usual[1]), ("x-why", why)):
        if value is not None:
            prop[key] = value
    return prop
