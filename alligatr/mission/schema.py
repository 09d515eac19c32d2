"""JSON Schema checking with quantities, and the diagnostics that point at the source.

Schemas (the mission's own, ``mission.schema.json``, and each plugin's ``params_schema``) mark
a physical quantity with the keyword ``"x-quantity"``, whose value is a dimension name
(``length``, ``time``, ``speed``, ``angle``, ``frequency``, ``angular rate``,
``acceleration``, ``number``). Optional ``"x-min"``, ``"x-max"`` and ``"x-exclusive-min"``
bound it, in SI units: outside them the value is impossible for a multicopter mission (an
error, E103). ``"x-usual-min"`` and ``"x-usual-max"`` bound what is usual: outside them the
value is possible but more likely a slip of the unit or the decimal point (a warning, W103).
``"x-why"`` says, in a few words, where the bounds come from, and ``"x-usual-why"`` where the
usual range does when that is another reason; they begin the diagnostics' hints.
:func:`validate` reports every problem as a located
:class:`~alligatr.errors.Diagnostic`; :func:`convert` then turns quantity strings into SI
floats and fills in defaults.
"""

from __future__ import annotations

import difflib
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

from alligatr.errors import Diagnostic, UnitError
from alligatr.mission.names import NAME_PATTERN, is_name, name_hint, name_problem
from alligatr.mission.yamlsrc import Path_, SourceMap
from alligatr.units import DIMENSIONS_BY_NAME, format_quantity, parse_quantity

Schema = Mapping[str, Any]


def _quantity_keyword(
    validator: Any, dimension: str, instance: Any, schema: Schema
) -> Iterator[ValidationError]:
    dim = DIMENSIONS_BY_NAME[dimension]
    if isinstance(instance, bool) or not isinstance(instance, (str, int, float)):
        yield ValidationError(f"expected {_article(dim.name)} such as "
                              f"{_example(dimension)}, got {_describe(instance)}",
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
    if validator.is_type(instance, "string") and not _ecma_pattern(pattern).search(instance):
        yield ValidationError(f"{instance!r} does not match {pattern!r}", validator="pattern")


@lru_cache(maxsize=256)
def _ecma_pattern(pattern: str) -> re.Pattern[str]:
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


def _describe(value: Any) -> str:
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


def validate(
    schema: Schema, data: Any, source: SourceMap, base: Path_ = (), *, what: str = "",
    whole: str = "the mission",
) -> list[Diagnostic]:
    """Every problem of ``data`` (found at ``base`` in ``source``) against ``schema``.

    Args:
        schema: The schema.
        data: The instance.
        source: Where the instance's parts stand.
        base: The instance's path in the document.
        what: A prefix for messages, such as ``"orbit: "``.
        whole: What the instance itself is called in messages (its path when it is empty).
    """
    errors = sorted(
        validator_for(schema).iter_errors(data),
        key=lambda e: [str(p) for p in e.absolute_path],
    )
    out: list[Diagnostic] = []
    seen: set[tuple[Path_, str]] = set()
    for err in errors:
        for d in _diagnose(err, schema, source, base, what, whole, data):
            key = ((*base, *err.absolute_path), d.message)
            if key not in seen:
                seen.add(key)
                out.append(d)
    return out


def _diagnose(
    err: ValidationError, root: Schema, source: SourceMap, base: Path_, what: str,
    whole: str = "the mission", data: Any = None,
) -> Iterator[Diagnostic]:
    path: Path_ = (*base, *err.absolute_path)
    where = source.value(path)
    schema = err.schema if isinstance(err.schema, Mapping) else {}
    name = _name(path) if path else whole
    kind = err.validator
    if list(err.absolute_schema_path)[-2:-1] == ["propertyNames"]:
        # The instance is the key, the path its mapping's: point at the key itself.
        yield _bad_key(err, schema, source, path, what, name, _at(data, err.absolute_path))
        return
    if "x-quantity" in schema and kind in ("type", "pattern"):
        return  # the x-quantity keyword explains the same problem better
    if kind == "items" and err.validator_value is False:
        return  # maxItems says the same in words
    if kind == "x-quantity":
        message = err.message
        hint = getattr(err, "hint", None) or "write a number and a unit"
        code = "E112" if "has no unit" in message else "E111"
        if "unknown unit" in message:
            code = "E110"
        yield Diagnostic(code, "error", f"{what}{name}: {message}", where, hint)
        return
    if kind in ("x-range", "x-usual"):
        usual = kind == "x-usual"
        yield Diagnostic("W103" if usual else "E103", "warning" if usual else "error",
                         f"{what}{name}: {err.message}", where, getattr(err, "hint", None))
        return
    if kind == "additionalProperties":
        allowed = list(schema.get("properties", {}))
        instance = err.instance if isinstance(err.instance, Mapping) else {}
        for key in instance:
            if key in allowed or _matches_pattern(schema, str(key)):
                continue
            close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            hint = (f"did you mean {close[0]!r}?" if close
                    else f"allowed here: {', '.join(allowed)}" if allowed else None)
            if _split_guard_tail(instance, str(key)):
                hint = ("a comma inside {...} ended the guard; quote it "
                        "(when: 'held(..., 3 s)') or write the transition in block style")
            yield Diagnostic("E101", "error", f"{what}unknown key {key!r} in {name}",
                             source.key((*path, key)), hint)
        return
    if kind == "required":
        missing = err.message.split("'")[1] if "'" in err.message else err.message
        desc = schema.get("properties", {}).get(missing, {}).get("description", "")
        yield Diagnostic("E100", "error", f"{what}{name} needs {missing!r}",
                         source.key(path) if path else where,
                         f"add {missing}: ..." + (f" ({desc})" if desc else ""))
        return
    if kind == "type":
        want = err.validator_value
        wants = " or ".join(want) if isinstance(want, list) else str(want)
        wants = wants.replace("object", "mapping").replace("array", "list")
        yield Diagnostic("E102", "error",
                         f"{what}{name} must be {_a_type(wants)}, not {_describe(err.instance)}",
                         where, _type_hint(wants, schema))
        return
    if kind == "enum":
        allowed = [str(o) for o in schema.get("enum", [])]
        options = ", ".join(allowed)
        close = difflib.get_close_matches(str(err.instance), allowed, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"choose one of: {options}"
        yield Diagnostic("E103", "error",
                         f"{what}{name}: {_describe(err.instance)} is not one of {options}",
                         where, hint)
        return
    if kind == "const":
        yield Diagnostic("E103", "error", f"{what}{name} must be {err.validator_value!r}",
                         where, f"write {err.validator_value}")
        return
    if kind in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        words = {"minimum": "at least", "maximum": "at most", "exclusiveMinimum": "more than",
                 "exclusiveMaximum": "less than"}[kind]
        yield Diagnostic("E103", "error",
                         f"{what}{name} must be {words} {err.validator_value}, not {err.instance}",
                         where, "change the value")
        return
    if kind in ("minItems", "maxItems"):
        n = len(err.instance) if isinstance(err.instance, list) else 0
        words = "at least" if kind == "minItems" else "at most"
        yield Diagnostic("E102", "error",
                         f"{what}{name} must have {words} {err.validator_value} items, not {n}",
                         where, schema.get("description") or "check the list")
        return
    if kind in ("minProperties",):
        yield Diagnostic("E102", "error", f"{what}{name} must not be empty", where,
                         schema.get("description") or "add an entry")
        return
    if kind == "pattern" and err.validator_value == NAME_PATTERN:
        title = str(schema.get("title") or "name")
        text = str(err.instance)
        hint = name_hint(text, _kind_of(title), _example_name(schema), named_elsewhere=False)
        yield Diagnostic("E104", "error", f"{what}{title} {text!r} {name_problem(text)}", where,
                         hint)
        return
    if kind == "pattern":
        yield Diagnostic("E103", "error", f"{what}{name}: {err.instance!r} does not match "
                         f"{err.validator_value}", where,
                         schema.get("description") or "change the value to match the pattern")
        return
    yield Diagnostic("E102", "error", f"{what}{name}: {err.message}", where,
                     schema.get("description"))


def _bad_key(err: ValidationError, schema: Schema, source: SourceMap, path: Path_, what: str,
             name: str, mapping: Any) -> Diagnostic:
    """A key that its mapping's ``propertyNames`` refuses, such as a phase called ``rgv.b``."""
    key = str(err.instance)
    where = source.key((*path, key))
    title = str(schema.get("title") or "key")
    if schema.get("pattern") != NAME_PATTERN:
        return Diagnostic("E103", "error", f"{what}{title} {key!r} is not allowed in {name}: "
                          f"{err.message}", where, schema.get("description") or "rename it")
    taken = [k for k in mapping if isinstance(k, str) and is_name(k)] if isinstance(
        mapping, Mapping) else []
    return Diagnostic("E104", "error", f"{what}{title} {key!r} {name_problem(key)}", where,
                      name_hint(key, _kind_of(title), _example_name(schema), taken))


def _kind_of(title: str) -> str:
    """What a name names, as a prefix of a suggested one: "safety rule name" is safety_rule."""
    return title.removesuffix(" name").replace(" ", "_") or "name"


def _example_name(schema: Schema) -> str:
    examples = schema.get("examples")
    return str(examples[0]) if isinstance(examples, list) and examples else "search"


def _at(data: Any, path: Any) -> Any:
    """The part of ``data`` at ``path`` (keys and indices), or None."""
    for part in path:
        try:
            data = data[part]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _split_guard_tail(mapping: Mapping[Any, Any], key: str) -> bool:
    """Whether ``key`` looks like the rest of a guard that a flow mapping's comma cut off.

    ``{to: coarse, when: held(focus.speed < 0.2 m/s, 3 s)}`` reads as the guard
    ``held(focus.speed < 0.2 m/s`` and a key ``3 s)``.
    """
    if "when" not in mapping and "to" not in mapping:
        return False
    return ")" in key or key[:1].isdigit() or key.startswith(" ")


def _matches_pattern(schema: Schema, key: str) -> bool:
    return any(_ecma_pattern(p).search(key) for p in schema.get("patternProperties", {}))


def _a_type(wants: str) -> str:
    return ("an " if wants[0] in "aeiou" else "a ") + wants


def _type_hint(wants: str, schema: Schema) -> str:
    fixes = {
        "mapping": "write keys under it, one per line and indented (key: value), or {key: value}",
        "mapping or null": "write keys under it, one per line and indented (key: value)",
        "null or mapping": "write keys under it, one per line and indented (key: value)",
        "list": "write a list, such as [a, b], or one '- item' per line",
        "string": "write it as text",
        "integer": "write a whole number",
        "boolean": "write true or false",
        "string or boolean": "write a condition, such as drone.in_bounds",
        "string or mapping": "write a name, or a mapping with use: and its parameters",
    }
    fix = fixes.get(wants, f"write {_a_type(wants)}")
    desc = schema.get("description")
    return f"{fix} ({str(desc).rstrip('.')})" if desc else fix


def _name(path: Path_) -> str:
    if not path:
        return "the mission"
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def convert(schema: Schema, data: Any, root: Schema | None = None) -> Any:
    """``data`` with quantities in SI units and defaults filled in.

    Every ``x-quantity`` string becomes an SI float; every absent property that has a
    ``default`` gets it (converted too). ``data`` must be valid against ``schema``.
    """
    root = root if root is not None else schema
    if "$ref" in schema:
        ref = schema["$ref"]
        target: Any = root
        for part in ref.lstrip("#/").split("/"):
            target = target[part]
        merged = {**target, **{k: v for k, v in schema.items() if k != "$ref"}}
        return convert(merged, data, root)
    if "x-quantity" in schema:
        if data is None:
            return None
        return parse_quantity(str(data), DIMENSIONS_BY_NAME[schema["x-quantity"]]).value
    if isinstance(data, dict):
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties")
        out: dict[str, Any] = {}
        for key, value in data.items():
            sub = props.get(key, extra if isinstance(extra, Mapping) else {})
            out[key] = convert(sub, value, root)
        for key, sub in props.items():
            if key not in out and isinstance(sub, Mapping):
                resolved = _resolve(sub, root)
                if "default" in resolved:
                    out[key] = convert(sub, resolved["default"], root)
        return out
    if isinstance(data, list):
        prefix = schema.get("prefixItems")
        items = schema.get("items")
        result = []
        for i, value in enumerate(data):
            if isinstance(prefix, list) and i < len(prefix):
                sub = prefix[i]
            else:
                sub = items if isinstance(items, Mapping) else {}
            result.append(convert(sub, value, root))
        return result
    return data


def _resolve(schema: Schema, root: Schema) -> Schema:
    if "$ref" not in schema:
        return schema
    target: Any = root
    for part in schema["$ref"].lstrip("#/").split("/"):
        target = target[part]
    return {**target, **{k: v for k, v in schema.items() if k != "$ref"}}


def resolve_params(schema: Schema, raw: Mapping[str, Any]) -> dict[str, Any]:
    """Validate and convert a plugin's raw parameters (as a mission writes them).

    A convenience for tests and for building plugins by hand.

    Raises:
        ValueError: The parameters do not match the schema; the message lists every problem.
    """
    source = SourceMap("<params>")
    problems = validate(schema, dict(raw), source, whole="the parameters")
    if problems:
        raise ValueError("; ".join(p.message for p in problems))
    converted = convert(schema, dict(raw))
    assert isinstance(converted, dict)
    return converted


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
