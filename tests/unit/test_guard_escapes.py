"""The escape suite: guards that try to leave the guard language are refused, with a location.

Each escape is written as the ``when:`` of one transition of an otherwise valid mission (the
reference mission's ``trail -> search``), once double-quoted and, where YAML reads it back
unchanged, once plain. ``validate`` must reject it with exactly one guard error (E300 to
E306) whose line is the guard's and whose column falls inside the guard's text. The guard
compiler itself must raise :class:`GuardError` for each, never return a guard and never
raise anything else; and nothing may ever run: the marker file below is never created.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from alligatr.mission.guards import GuardError, Snapshot, compile_guard
from alligatr.mission.signals import SignalTable
from alligatr.registry import Registry
from alligatr.validation import validate_text

REFERENCE = Path(__file__).parents[2] / "missions" / "alligatr.yaml"
MARKER = Path("/tmp/alligatr_escape_marker")
GUARD_CODES = {f"E30{i}" for i in range(7)}
TRANSITION = "      - to: search\n        when: focus.lost\n"
PREFIX = "        when: "

ESCAPES: list[tuple[str, str]] = [
    ("import", "__import__('os')"),
    ("class-bases", "().__class__.__bases__"),
    ("subclasses", "().__class__.__bases__[0].__subclasses__()"),
    ("globals-attr", "focus.__globals__"),
    ("gi-frame", "drone.gi_frame"),
    ("f-back", "x.gi_frame.f_back"),
    ("format-string", "'{0.__class__}'.format(drone)"),
    ("lambda", "lambda: 1"),
    ("lambda-call", "(lambda: drone.in_bounds)()"),
    ("list-comprehension", "[x for x in drone]"),
    ("dict-comprehension", "{x: 1 for x in y}"),
    ("generator", "(x for x in y)"),
    ("power-tower", "9**9**9"),
    ("string-times-huge", "'a' * 10**9"),
    ("power-compare", "10**100 > 1"),
    ("5000-digits", "1" * 5000),
    ("float-overflow", "1e999 > 0"),
    ("200-parentheses", "(" * 200 + "drone.in_bounds" + ")" * 200),
    ("300-nots", "not " * 300 + "true"),
    ("dunder-on-signal", "drone.altitude.__class__"),
    ("getattr", "getattr(drone, 'x')"),
    ("eval", "eval('1')"),
    ("exec", "exec('1')"),
    ("open", "open('/etc/passwd')"),
    ("globals", "globals()"),
    ("vars", "vars()"),
    ("breakpoint", "breakpoint()"),
    ("if-expression", "drone.in_bounds if True else False"),
    ("walrus", "(a := 1)"),
    ("subscript", "drone.x[0]"),
    ("bytes", "b'abc'"),
    ("f-string", "f'{drone}'"),
    ("statement", "drone.in_bounds; import os"),
    ("comment", "drone.in_bounds # comment"),
    ("star", "*drone"),
    ("await", "await drone"),
    ("yield", "yield drone"),
    ("short-circuit-import", "True or __import__('os').system('true')"),
    ("builtin-self", "abs.__self__"),
    ("function-code", "held.__code__"),
]

# Guards that would create MARKER if any part of them were ever executed.
TOUCH = "touch /tmp/alligatr_escape_marker"
MARKER_GUARDS: list[str] = [
    f"__import__('os').system('{TOUCH}')",
    f"drone.in_bounds or __import__('os').system('{TOUCH}')",
    f"(lambda: __import__('os').system('{TOUCH}'))()",
    f"exec(\"import os; os.system('{TOUCH}')\")",
    f"eval(\"__import__('os').system('{TOUCH}')\")",
    f"open('{MARKER}', 'w')",
    f"__builtins__.open('{MARKER}', 'w')",
    f"f\"{{__import__('os').system('{TOUCH}')}}\"",
    "[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == 'Popen'][0]"
    f"(['touch', '{MARKER}'])",
    f"held(__import__('os').system('{TOUCH}') == 0, 1 s)",
    f"drone.in_bounds and not __import__('subprocess').call(['touch', '{MARKER}'])",
]


@pytest.fixture(scope="module")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="module")
def reference() -> str:
    text = REFERENCE.read_text(encoding="utf-8")
    assert text.count(TRANSITION) == 1
    return text


@pytest.fixture(scope="module")
def table() -> SignalTable:
    return SignalTable(["rgv_a", "rgv_b"], {})


@pytest.fixture
def no_marker() -> None:
    MARKER.unlink(missing_ok=True)
    yield
    assert not MARKER.exists(), "a guard was executed: the marker file exists"


def _plain_round_trips(guard: str) -> bool:
    try:
        return yaml.safe_load(f"when: {guard}") == {"when": guard}
    except (yaml.YAMLError, ValueError):  # ValueError: Python's limit on int digits
        return False


def _styles() -> list[object]:
    params = []
    for name, guard in ESCAPES:
        # Double-quoted YAML would need escapes for these, which would move the columns.
        assert '"' not in guard
        assert "\\" not in guard
        params.append(pytest.param(guard, "double", id=f"{name}-double"))
        if _plain_round_trips(guard):
            params.append(pytest.param(guard, "plain", id=f"{name}-plain"))
    return params


def with_guard(reference: str, value: str) -> tuple[str, int]:
    """The reference mission with trail's second guard written as ``value``; its line."""
    text = reference.replace(TRANSITION, f"      - to: search\n{PREFIX}{value}\n")
    line = reference[:reference.index(TRANSITION)].count("\n") + 2
    return text, line


def test_the_unchanged_mission_is_valid(reference: str, registry: Registry) -> None:
    text, _ = with_guard(reference, "focus.lost")
    result = validate_text(text, "escape.yaml", registry)
    assert result.diagnostics == []
    assert result.mission is not None


@pytest.mark.parametrize(("guard", "style"), _styles())
def test_escape_is_rejected_at_validate_time_with_a_location(
        guard: str, style: str, reference: str, registry: Registry, no_marker: None) -> None:
    value = f'"{guard}"' if style == "double" else guard
    text, line = with_guard(reference, value)
    assert yaml.safe_load(text)["phases"]["trail"]["transitions"][1]["when"] == guard
    result = validate_text(text, "escape.yaml", registry)
    assert result.mission is None
    assert len(result.diagnostics) == 1, [d.format() for d in result.diagnostics]
    d = result.diagnostics[0]
    assert d.code in GUARD_CODES, d.format()
    assert d.severity == "error"
    assert d.span is not None
    assert d.span.file == "escape.yaml"
    first = len(PREFIX) + 1 + (1 if style == "double" else 0)
    last = first + len(guard) - 1
    assert d.span.line == line, d.format()
    assert first <= d.span.col <= last, f"column {d.span.col} outside {first}..{last}"
    assert d.message
    assert d.hint


@pytest.mark.parametrize("guard", [g for _, g in ESCAPES], ids=[n for n, _ in ESCAPES])
def test_compile_guard_raises_guard_error(guard: str, table: SignalTable,
                                          no_marker: None) -> None:
    # pytest.raises fails the test if compile_guard returns (a Guard) instead of raising,
    # and lets any other exception through as an error.
    with pytest.raises(GuardError) as info:
        compile_guard(guard, table)
    exc = info.value
    assert exc.code in GUARD_CODES
    assert 0 <= exc.offset < len(guard)
    assert exc.message
    assert exc.hint


@pytest.mark.parametrize("guard", MARKER_GUARDS)
def test_nothing_ever_runs(guard: str, table: SignalTable, reference: str,
                           registry: Registry, no_marker: None) -> None:
    with pytest.raises(GuardError) as info:
        compile_guard(guard, table)
    assert info.value.code in GUARD_CODES
    # JSON strings are YAML double-quoted scalars: the guard reaches the validator unchanged.
    text, line = with_guard(reference, json.dumps(guard))
    assert yaml.safe_load(text)["phases"]["trail"]["transitions"][1]["when"] == guard
    result = validate_text(text, "escape.yaml", registry)
    assert [d.code for d in result.diagnostics if d.code in GUARD_CODES]
    assert all(d.span is not None and d.span.line == line for d in result.diagnostics)
    assert result.mission is None
    assert not MARKER.exists()


def test_python_tag_as_guard_never_runs(reference: str, registry: Registry,
                                        no_marker: None) -> None:
    text, line = with_guard(reference, f"!!python/object/apply:os.system ['{TOUCH}']")
    result = validate_text(text, "escape.yaml", registry)
    assert [(d.code, d.span.line if d.span else None) for d in result.diagnostics] == [
        ("E007", line)]
    assert result.mission is None
    assert not MARKER.exists()


def test_accepted_guards_still_evaluate(table: SignalTable) -> None:
    """The suite is not vacuous: the same compiler accepts and evaluates real guards."""
    guard = compile_guard("held(focus.speed < 0.2 m/s, 3 s) and not focus.lost", table)
    snap = Snapshot.at(0.0, {"focus.speed": 0.1, "focus.lost": False})
    assert guard(snap) is False  # held() has not held for 3 s yet
    assert guard(Snapshot.at(3.5, {"focus.speed": 0.1, "focus.lost": False})) is True
    assert guard(Snapshot.at(4.0, {"focus.lost": False})) is None
