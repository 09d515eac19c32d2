"""Property tests: the validator and the guard compiler never raise, whatever they are fed.

(a) The reference mission's data, mutated (a key deleted or renamed, a value replaced, a
    transition duplicated, a guard rewritten) and dumped again, validates without raising: to
    a mission, or to at least one error, and every diagnostic points inside the file.
(b) Arbitrary text, arbitrary bytes and arbitrary YAML documents never make it raise.
(c) Random guard-ish text never makes ``compile_guard`` raise anything but ``GuardError``;
    a guard it accepts evaluates on any snapshot to True, False or None, quickly. Well-typed
    generated guards are accepted and evaluate as a small reference evaluator says.

Every test is derandomized (the same examples on every run) and keeps no example database.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st

from alligatr.errors import Span
from alligatr.mission.codes import CODES
from alligatr.mission.guards import Guard, GuardError, Snapshot, compile_guard
from alligatr.mission.loader import LoadResult
from alligatr.mission.signals import BOOL, NumType, SignalTable
from alligatr.registry import Registry
from alligatr.units import LENGTH, NUMBER, SPEED, TIME
from alligatr.validation import validate_path, validate_text

REFERENCE = Path(__file__).parents[2] / "missions" / "alligatr.yaml"
REFERENCE_TEXT = REFERENCE.read_text(encoding="utf-8")
REFERENCE_DATA: dict[str, Any] = yaml.safe_load(REFERENCE_TEXT)
REGISTRY = Registry()
GUARD_CODES = {code for code in CODES if code.startswith("E3")}


def fuzz(n: int) -> settings:
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---------------------------------------------------------------------------------------------
# What every validation result must satisfy


def _inside(span: Span, lines: list[str]) -> bool:
    # A position may sit just past a line's last character (the end of input, a missing
    # value), and on the empty line after a final newline.
    return 1 <= span.line <= len(lines) and 1 <= span.col <= len(lines[span.line - 1]) + 1


def check_result(text: str, result: LoadResult, file: str) -> None:
    lines = text.split("\n")
    errors = [d for d in result.diagnostics if d.severity == "error"]
    if result.mission is None:
        assert errors, "no mission, yet no error says why"
    else:
        assert not errors, [d.format() for d in errors]
    for d in result.diagnostics:
        assert d.span is not None, d.format()
        assert d.span.file == file
        assert _inside(d.span, lines), f"{d.format()} points outside the file"
        for r in d.related:
            assert _inside(r.span, lines), f"{d.format()}: note outside the file"


def validate(text: str) -> LoadResult:
    return validate_text(text, "fuzz.yaml", REGISTRY)


def test_reference_round_trips() -> None:
    """The baseline of the mutation tests: the reference, dumped again, is still valid."""
    text = yaml.safe_dump(REFERENCE_DATA, sort_keys=False, allow_unicode=True)
    result = validate(text)
    assert result.diagnostics == []
    assert result.mission is not None


# ---------------------------------------------------------------------------------------------
# (a) Mutations of the reference mission's data

SCHEMA_WORDS = [
    "mission", "format", "description", "field", "size", "altitude", "home", "standoff",
    "targets", "marker", "sensors", "resolution", "fov", "rate", "mount", "detector",
    "planner", "vote", "window", "majority", "estimate_window", "collection", "coarse", "fine",
    "joint", "limits", "mission_time", "then", "safety", "name", "to", "when", "except",
    "only", "initial", "final", "phases", "motion", "use", "collect", "kind", "target",
    "sensor", "transitions", "focus", "drone", "all", "next_target", "complete", "search",
    "rgv_a", "<<",
]
QUANTITIES = ["30 ft", "60 s", "2 m/s", "70 deg", "30 Hz", "30", "-30 ft", "0 ft", "1e12 m",
              "30 feet", "ft", "", " ", "8 min", "0.2", "nan", "inf"]
GUARDISH = "abcdefghilmnorstuvwxyz_.0123456789 ()<>=!+-*/,'\"#[]{}:;~%&|@\\\t\n"
GUARD_WORDS = [
    "drone.in_bounds", "drone.altitude", "focus.speed", "focus.lost", "rgv_a.in_view",
    "next_target.coarse_done", "all_localized", "joint_done", "phase.elapsed", "held",
    "recently", "abs", "min", "max", "and", "or", "not", "true", "false", "3 s", "0.2 m/s",
    "30 ft", "1", "0", "<", ">=", "==", "!=", "+", "-", "*", "/", "(", ")", ",", "__class__",
    "lambda", "if", "else", "import", "**",
]

scalars = (st.none() | st.booleans() | st.integers(-10**9, 10**9)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20)
           | st.sampled_from(QUANTITIES + SCHEMA_WORDS))
keys = st.sampled_from(SCHEMA_WORDS) | st.text(max_size=12) | st.integers(-5, 5)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(keys, inner, max_size=4),
    max_leaves=12)
guard_text = (st.text(alphabet=GUARDISH, max_size=60)
              | st.lists(st.sampled_from(GUARD_WORDS), max_size=12).map(" ".join))

Path_ = tuple[Any, ...]


def _paths(node: Any, path: Path_ = ()) -> list[Path_]:
    out = [path]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*path, i))
    return out


def _get(data: Any, path: Path_) -> Any:
    for part in path:
        data = data[part]
    return data


@st.composite
def mutated_reference(draw: st.DrawFn) -> Any:
    data: Any = copy.deepcopy(REFERENCE_DATA)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(data)
        kind = draw(st.sampled_from(["delete", "replace", "rename", "duplicate", "guard"]))
        if kind == "guard":
            whens = [p for p in paths if p and p[-1] == "when"]
            if whens:
                path = draw(st.sampled_from(whens))
                _get(data, path[:-1])["when"] = draw(guard_text)
                continue
            kind = "replace"
        if kind == "duplicate":
            lists = [p for p in paths if isinstance(_get(data, p), list) and _get(data, p)]
            if lists:
                seq = _get(data, draw(st.sampled_from(lists)))
                seq.insert(draw(st.integers(0, len(seq))), copy.deepcopy(
                    draw(st.sampled_from(seq))))
                continue
            kind = "replace"
        inner = [p for p in paths if p]
        if not inner:  # the whole document was replaced by a scalar
            data = draw(values)
            continue
        path = draw(st.sampled_from(inner))
        parent = _get(data, path[:-1])
        last = path[-1]
        if kind == "delete":
            del parent[last]
        elif kind == "replace":
            parent[last] = draw(values)
        elif isinstance(parent, dict):  # rename
            new = draw(keys)
            parent[new] = parent.pop(last)
        else:
            parent[last] = draw(values)
    return data


@fuzz(150)
@given(mutated_reference())
def test_mutated_reference_never_raises(data: Any) -> None:
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    result = validate(text)
    check_result(text, result, "fuzz.yaml")


@fuzz(40)
@given(mutated_reference())
def test_mutated_reference_diagnostics_have_message_and_hint(data: Any) -> None:
    result = validate(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
    for d in result.diagnostics:
        assert d.message.strip(), d.format()
        assert d.hint is not None, f"no hint: {d.format()}"
        assert d.hint.strip(), f"empty hint: {d.format()}"


@fuzz(80)
@given(st.data())
def test_edited_reference_text_never_raises(data: st.DataObject) -> None:
    """Character-level damage: text cut out, pasted in or swapped anywhere in the file."""
    text = REFERENCE_TEXT
    for _ in range(data.draw(st.integers(1, 4))):
        start = data.draw(st.integers(0, len(text)))
        end = data.draw(st.integers(start, min(len(text), start + 40)))
        text = text[:start] + data.draw(st.text(alphabet=GUARDISH + "-&*!|>%@`",
                                                max_size=10)) + text[end:]
    check_result(text, validate(text), "fuzz.yaml")


@pytest.mark.parametrize("section", ["collection", "limits", "planner", "safety", "description"])
def test_optional_sections_may_be_left_out(section: str) -> None:
    data = copy.deepcopy(REFERENCE_DATA)
    del data[section]
    text = yaml.safe_dump(data, sort_keys=False)
    result = validate(text)
    check_result(text, result, "fuzz.yaml")
    assert not result.errors, [d.format() for d in result.errors]


# ---------------------------------------------------------------------------------------------
# (b) Arbitrary input


def assert_spans_inside(text: str, result: LoadResult) -> None:
    lines = text.split("\n")
    for d in result.diagnostics:
        assert d.span is not None
        assert _inside(d.span, lines), d.format()


@fuzz(200)
@given(st.text(max_size=300))
def test_arbitrary_text_never_raises(text: str) -> None:
    assert_spans_inside(text, validate(text))


@fuzz(100)
@given(st.text(max_size=200))
@example("")
@example("~")
@example("null\n")
@example("---\n")
@example("# nothing yet\n---\n")
@example("[]")
@example("42")
def test_arbitrary_text_is_a_mission_or_an_error(text: str) -> None:
    check_result(text, validate(text), "fuzz.yaml")


yaml_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=30)
    | st.sampled_from(QUANTITIES + SCHEMA_WORDS),
    lambda inner: st.lists(inner, max_size=5)
    | st.dictionaries(st.sampled_from(SCHEMA_WORDS) | st.text(max_size=10), inner, max_size=5),
    max_leaves=30)


@fuzz(150)
@given(yaml_values, st.sampled_from([None, False, True]))
def test_arbitrary_yaml_never_raises(value: Any, flow: bool | None) -> None:
    text = yaml.safe_dump(value, default_flow_style=flow, allow_unicode=True)
    assert_spans_inside(text, validate(text))


@fuzz(60)
@given(yaml_values)
def test_arbitrary_yaml_is_a_mission_or_an_error(value: Any) -> None:
    text = yaml.safe_dump(value, allow_unicode=True)
    check_result(text, validate(text), "fuzz.yaml")


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz") / "mission.yaml"


@fuzz(100)
@given(raw=st.binary(max_size=300) | st.builds(
    lambda head, junk, tail: REFERENCE_TEXT.encode()[:head] + junk + REFERENCE_TEXT.encode()[
        head + tail:],
    st.integers(0, len(REFERENCE_TEXT)), st.binary(min_size=1, max_size=4), st.integers(0, 4)))
def test_arbitrary_bytes_never_raise(scratch: Path, raw: bytes) -> None:
    scratch.write_bytes(raw)
    result = validate_path(scratch, REGISTRY)
    if result.mission is None:
        assert result.errors
    for d in result.diagnostics:
        assert d.span is not None
        assert d.span.line >= 1, d.format()
        assert d.span.col >= 1, d.format()


# ---------------------------------------------------------------------------------------------
# (c) Guards

TABLE = SignalTable(["rgv_a", "rgv_b"], {"field.width": 45.72, "collection.coarse": 60.0})
BOOL_SIGNALS = sorted(n for n, e in TABLE.entries.items() if e.type == BOOL)
NUM_SIGNALS = {dim: sorted(n for n, e in TABLE.entries.items()
                           if e.type == NumType(dim) and not e.is_constant)
               for dim in (LENGTH, TIME, SPEED, NUMBER)}
CONSTANTS = {n: e.constant for n, e in TABLE.entries.items() if e.is_constant}
NUMERIC = [n for n, e in TABLE.entries.items() if isinstance(e.type, NumType)]


@st.composite
def snapshots(draw: st.DrawFn) -> Snapshot:
    now = draw(st.floats(0, 1e6))
    values: dict[str, float | bool] = {}
    stamps: dict[str, float] = {}
    for name in draw(st.lists(st.sampled_from(sorted(TABLE.entries)), max_size=12)):
        entry = TABLE.entries[name]
        if entry.type == BOOL:
            values[name] = draw(st.booleans())
        else:
            values[name] = draw(st.floats(allow_nan=True, allow_infinity=True))
        if draw(st.booleans()):
            stamps[name] = draw(st.floats(-1e6, 2e6))
    return Snapshot(now, values, stamps)


def _evaluate_quickly(guard: Guard, snaps: list[Snapshot]) -> None:
    outcomes = []
    start = time.perf_counter()
    rounds = 0
    while rounds < 100:
        for s in snaps:
            outcomes.append(guard(s))
        rounds += len(snaps)
    mean = (time.perf_counter() - start) / rounds
    assert set(outcomes) <= {True, False, None}
    assert all(o is None or type(o) is bool for o in outcomes)
    # A sanity bound only (benchmarks/ measures speed): an evaluation is microseconds.
    assert mean < 1e-3, f"{mean * 1e6:.0f} us per evaluation of {guard.source!r}"


def compile_or_error(text: str) -> Guard | GuardError:
    """The compiled guard, or the GuardError it raised (any other exception propagates)."""
    try:
        return compile_guard(text, TABLE)
    except GuardError as exc:
        return exc


# Well-typed guards, each with a reference evaluation (Kleene logic, unknown as None).
Env = dict[str, Any]
Eval = Callable[[Env], Any]
Term = tuple[str, Eval, bool]  # text, evaluator, is a bare number (no unit)
UNITS = {LENGTH: [("m", 1.0), ("ft", 0.3048), ("km", 1000.0)],
         TIME: [("s", 1.0), ("min", 60.0), ("ms", 0.001)],
         SPEED: [("m/s", 1.0), ("km/h", 1000.0 / 3600.0), ("ft/s", 0.3048)]}
DIMS = [LENGTH, TIME, SPEED, NUMBER]


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _arith(op: Callable[[float, float], float], a: Eval, b: Eval) -> Eval:
    def ev(env: Env) -> Any:
        x, y = a(env), b(env)
        if x is None or y is None:
            return None
        return _finite(op(float(x), float(y)))
    return ev


def _read(name: str) -> Eval:
    if name in CONSTANTS:
        value = CONSTANTS[name]
        return lambda env: value
    return lambda env: env.get(name)


def _literal(dim: Any) -> st.SearchStrategy[Term]:
    numbers = st.integers(0, 1000).map(str) | st.decimals(0, 100, places=1).map(str)
    if dim == NUMBER:
        return numbers.map(lambda t: (t, lambda env, v=float(t): v, True))
    return st.tuples(numbers, st.sampled_from(UNITS[dim])).map(
        lambda p: (f"{p[0]} {p[1][0]}", lambda env, v=float(p[0]) * p[1][1]: v, False))


def numeric(dim: Any, depth: int) -> st.SearchStrategy[Term]:
    names = NUM_SIGNALS[dim] + [n for n in CONSTANTS if TABLE.entries[n].type == NumType(dim)]
    leaf = _literal(dim) | st.sampled_from(names).map(lambda n: (n, _read(n), False))
    if depth <= 0:
        return leaf
    sub = numeric(dim, depth - 1)
    factor = st.integers(1, 9).map(str)

    def same(op: str, fn: Callable[[float, float], float]) -> st.SearchStrategy[Term]:
        return st.tuples(sub, sub).map(
            lambda ab: (f"({ab[0][0]} {op} {ab[1][0]})", _arith(fn, ab[0][1], ab[1][1]),
                        ab[0][2] and ab[1][2]))

    def scaled(op: str, fn: Callable[[float, float], float]) -> st.SearchStrategy[Term]:
        return st.tuples(sub, factor).map(
            lambda ak: (f"({ak[0][0]} {op} {ak[1]})",
                        _arith(fn, ak[0][1], lambda env, k=float(ak[1]): k), ak[0][2]))

    def unary(t: Term) -> Term:
        text, ev, bare = t
        return (f"(-{text})", lambda env: None if ev(env) is None else -1.0 * float(ev(env)),
                bare)

    def absolute(t: Term) -> Term:
        return (f"abs({t[0]})", lambda env: None if t[1](env) is None else abs(float(t[1](env))),
                t[2])

    def extreme(name: str, pick: Callable[..., float]) -> st.SearchStrategy[Term]:
        def build(ts: list[Term]) -> Term:
            def ev(env: Env) -> Any:
                vs = [t[1](env) for t in ts]
                return None if any(v is None for v in vs) else pick(float(v) for v in vs)
            return (f"{name}({', '.join(t[0] for t in ts)})", ev, all(t[2] for t in ts))
        return st.lists(sub, min_size=2, max_size=3).map(build)

    # Adding a bare number to a quantity is a unit error, so + and - pair like with like.
    plus = same("+", lambda x, y: x + y) | same("-", lambda x, y: x - y)
    if dim != NUMBER:
        plus = plus.filter(lambda t: not t[2])
    return (leaf | plus | scaled("*", lambda x, y: x * y) | scaled("/", lambda x, y: x / y)
            | sub.map(unary) | sub.map(absolute) | extreme("min", min) | extreme("max", max))


CMP = {"<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b,
       ">=": lambda a, b: a >= b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b}


def _kleene_and(values: list[Any]) -> Any:
    if any(v is False for v in values):
        return False
    return None if any(v is None for v in values) else True


def _kleene_or(values: list[Any]) -> Any:
    if any(v is True for v in values):
        return True
    return None if any(v is None for v in values) else False


@st.composite
def comparison(draw: st.DrawFn) -> tuple[str, Eval]:
    dim = draw(st.sampled_from(DIMS))
    terms = draw(st.lists(numeric(dim, 1), min_size=2, max_size=3))
    if dim != NUMBER:
        # A bare number compared with a quantity needs a unit; leave such pairs out.
        assume(not any(t[2] for t in terms))
    ops = [draw(st.sampled_from(sorted(CMP))) for _ in terms[1:]]
    text = terms[0][0] + "".join(f" {op} {t[0]}" for op, t in zip(ops, terms[1:], strict=True))

    def ev(env: Env) -> Any:
        vals = [t[1](env) for t in terms]
        results = [None if a is None or b is None else CMP[op](a, b)
                   for op, a, b in zip(ops, vals[:-1], vals[1:], strict=True)]
        return _kleene_and(results)
    return (text, ev)


def _bool_leaf() -> st.SearchStrategy[tuple[str, Eval]]:
    return (st.sampled_from(BOOL_SIGNALS).map(lambda n: (n, _read(n)))
            | st.sampled_from([("true", lambda env: True), ("false", lambda env: False)])
            | comparison())


def _extend(inner: st.SearchStrategy[tuple[str, Eval]]) -> st.SearchStrategy[tuple[str, Eval]]:
    def neg(t: tuple[str, Eval]) -> tuple[str, Eval]:
        return (f"not ({t[0]})", lambda env: None if t[1](env) is None else not t[1](env))

    def junction(word: str, fold: Callable[[list[Any]], Any]) -> Any:
        return st.lists(inner, min_size=2, max_size=3).map(lambda ts: (
            "(" + f" {word} ".join(t[0] for t in ts) + ")",
            lambda env: fold([t[1](env) for t in ts])))

    def held(t: tuple[str, Eval]) -> tuple[str, Eval]:
        # On a guard's first tick, held() is false whatever its condition (or unknown).
        return (f"held({t[0]}, 3 s)", lambda env: None if t[1](env) is None else False)

    def recently(t: tuple[str, Eval]) -> tuple[str, Eval]:
        # On its first tick, recently() is true if its condition is, and otherwise unknown: the
        # phase is younger than its window.
        return (f"recently({t[0]}, 2 s)", lambda env: True if t[1](env) is True else None)

    def equal(ab: tuple[tuple[str, Eval], tuple[str, Eval]]) -> tuple[str, Eval]:
        (ta, ea), (tb, eb) = ab
        return (f"({ta}) == ({tb})", lambda env: None if ea(env) is None or eb(env) is None
                else ea(env) == eb(env))
    return (inner.map(neg) | junction("and", _kleene_and) | junction("or", _kleene_or)
            | inner.map(held) | inner.map(recently) | st.tuples(inner, inner).map(equal))


well_typed_guards = st.recursive(_bool_leaf(), _extend, max_leaves=6)


def _splice(text: str, at: int, length: int, junk: str) -> str:
    at %= len(text) + 1
    return text[:at] + junk + text[at + length:]


# Guard-ish noise, well-typed guards, and well-typed guards with a few characters damaged.
any_guard_text = guard_text | well_typed_guards.map(lambda g: g[0]) | st.builds(
    _splice, well_typed_guards.map(lambda g: g[0]), st.integers(0, 10**4), st.integers(0, 3),
    st.text(alphabet=GUARDISH, max_size=3))


@fuzz(600)
@given(any_guard_text, st.lists(snapshots(), min_size=1, max_size=5))
def test_random_guard_text_raises_only_guard_error(text: str, snaps: list[Snapshot]) -> None:
    guard = compile_or_error(text)
    event(f"compile: {guard.code if isinstance(guard, GuardError) else 'accepted'}")
    if isinstance(guard, GuardError):
        assert guard.code in GUARD_CODES
        assert guard.message
        assert guard.hint
        assert 0 <= guard.offset <= len(text)
        return
    assert isinstance(guard, Guard)
    _evaluate_quickly(guard, snaps)




@st.composite
def environments(draw: st.DrawFn, guard: Guard) -> Env:
    env: Env = {}
    for name in sorted(guard.reads):
        if draw(st.integers(0, 4)) == 0:
            continue  # unknown
        entry = TABLE.entries[name]
        env[name] = (draw(st.booleans()) if entry.type == BOOL
                     else draw(st.floats(-1e6, 1e6) | st.sampled_from([0.0, 1.0, 9.144])))
    return env


@fuzz(400)
@given(well_typed_guards, st.data())
def test_well_typed_guards_compile_and_evaluate_as_specified(
        generated: tuple[str, Eval], data: st.DataObject) -> None:
    text, reference = generated
    guard = compile_or_error(text)
    if isinstance(guard, GuardError):
        # Only the size limits may refuse a well-typed guard.
        assert guard.code == "E305", f"{guard.code} {guard.message} at {guard.offset}: {text}"
        assume(False)
    assert isinstance(guard, Guard)
    assert guard.reads <= set(TABLE.entries) - set(CONSTANTS)
    for _ in range(3):
        env = data.draw(environments(guard))
        guard.reset()
        got = guard(Snapshot.at(data.draw(st.floats(0, 1e6)), env))
        assert got is reference(env), f"{text} on {env}: got {got}, expected {reference(env)}"
