"""Valid data converted: quantity strings to SI floats, absent properties to their defaults."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from alligatr.mission.schema.diagnostics import validate
from alligatr.mission.schema.keywords import Schema
from alligatr.mission.yamlsrc import SourceMap
from alligatr.units import DIMENSIONS_BY_NAME, parse_quantity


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
