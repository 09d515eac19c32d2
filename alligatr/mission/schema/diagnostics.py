"""Every JSON Schema error as a located diagnostic a person reads (E1xx).

:func:`validate` points each one at its key or value in the source, in words: a misspelt key
with the closest allowed one, a list where a mapping belongs with how to write one.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterator, Mapping
from typing import Any

from jsonschema.exceptions import ValidationError

from alligatr.errors import Diagnostic
from alligatr.mission.names import NAME_PATTERN, is_name, name_hint, name_problem
from alligatr.mission.schema.keywords import Schema, describe, ecma_pattern, validator_for
from alligatr.mission.yamlsrc import Path_, SourceMap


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
                         f"{what}{name} must be {_a_type(wants)}, not {describe(err.instance)}",
                         where, _type_hint(wants, schema))
        return
    if kind == "enum":
        allowed = [str(o) for o in schema.get("enum", [])]
        options = ", ".join(allowed)
        close = difflib.get_close_matches(str(err.instance), allowed, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"choose one of: {options}"
        yield Diagnostic("E103", "error",
                         f"{what}{name}: {describe(err.instance)} is not one of {options}",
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
    return any(ecma_pattern(p).search(key) for p in schema.get("patternProperties", {}))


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
