"""The guard language: safe, typed, unit-aware conditions, compiled once into closures.

A guard such as ``held(focus.speed < 0.2 m/s, 3 s) and not focus.lost`` is Python expression
syntax with three additions: quantities (a number followed by a unit), the temporal functions
``held`` and ``recently``, and three-valued logic. It is parsed with :mod:`ast` and checked
against a whitelist of node types; it never reaches ``eval`` or ``exec``. Every name must be in
the mission's :class:`~alligatr.mission.signals.SignalTable`, every function in
:data:`FUNCTIONS`, and the whole expression must type-check as a boolean with consistent units.

At run time a guard reads an immutable :class:`Snapshot`. A signal that is missing, or older
than its catalogue's staleness bound, is *unknown*; unknown spreads through comparisons and
arithmetic, ``and``/``or``/``not`` follow Kleene's rules (``false and unknown`` is false,
``true or unknown`` is true), and a transition fires only when its guard is true. A guard that
cannot be decided therefore never fires, and evaluation never raises.
"""

from __future__ import annotations

import ast
import difflib
import math
import numbers
import operator
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from alligatr.errors import GuardError as GuardError  # re-exported: the guards raise it
from alligatr.mission.signals import BOOL, BoolType, GType, NumType, SignalTable
from alligatr.units import (
    MAX_MAGNITUDE,
    NUMBER,
    TIME,
    UNIT_AFTER_NUMBER_RE,
    UNITS,
    Dimension,
    close_unit,
    example_for,
)

MAX_GUARD_CHARS = 1000
MAX_AST_NODES = 200
MAX_NESTING = 32
MAX_NUMBER_CHARS = 40

Value = bool | float | None
Evaluator = Callable[["Snapshot"], Value]


@dataclass(frozen=True)
class Snapshot:
    """The world as the guards see it at one planner tick. Immutable by contract.

    Attributes:
        time_s: The clock's time of the tick, in seconds.
        values: Signal name to value (a float in SI units, or a bool). A value of the wrong
            kind (text, a number for a boolean signal, NaN or an infinity) reads as unknown.
        stamps: Signal name to the clock time its value was measured. A signal that can go
            stale (the catalogue gives it a bound) is unknown without a stamp, or with one
            older than its bound.
    """

    time_s: float
    values: Mapping[str, float | bool]
    stamps: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def at(cls, time_s: float, values: Mapping[str, float | bool]) -> Snapshot:
        """A snapshot whose every value was measured at ``time_s`` (fresh)."""
        return cls(time_s, values, dict.fromkeys(values, time_s))


# ---------------------------------------------------------------------------------------------
# The abstract form of a guard, for the validator's analysis of shadowed and overlapping guards.


@dataclass(frozen=True)
class Atom:
    """An elementary condition, for the validator's analysis.

    ``key`` identifies it: a boolean signal's name, or the text of an opaque sub-expression.
    Comparisons of one signal with a constant carry ``signal``, ``op`` and ``bound`` so the
    analysis can reason about intervals.
    """

    key: str
    signal: str | None = None
    op: str | None = None
    bound: float | None = None
    # What the guard wrote, and where in it: for the validator's messages. ``implied_by`` names
    # the call an atom stands for when the guard did not write it (held's phase.elapsed).
    text: str = field(default="", compare=False)
    offset: int = field(default=0, compare=False)
    implied_by: str = field(default="", compare=False)


@dataclass(frozen=True)
class Logic:
    """A boolean formula over atoms: ``kind`` is and, or, not, atom or const."""

    kind: str
    args: tuple[Logic, ...] = ()
    atom: Atom | None = None
    value: bool | None = None


def _and(parts: Sequence[Logic]) -> Logic:
    return Logic("and", tuple(parts))


def _or(parts: Sequence[Logic]) -> Logic:
    return Logic("or", tuple(parts))


# ---------------------------------------------------------------------------------------------
# Functions


@dataclass(frozen=True)
class Function:
    """A function a guard may call: its signature for the docs and its arity."""

    name: str
    signature: str
    doc: str
    min_args: int
    max_args: int


FUNCTIONS: dict[str, Function] = {
    f.name: f
    for f in (
        Function("held", "held(condition, duration) -> boolean",
                 "True once `condition` has been true at every tick for `duration` (a constant "
                 "time), counted from the later of the phase's entry and the last tick it was "
                 "not true. Declares a debounce in the mission instead of in code.", 2, 2),
        Function("recently", "recently(condition, duration) -> boolean",
                 "True if `condition` was true at some tick within the last `duration` of this "
                 "phase; unknown while the phase is younger than `duration` and the condition "
                 "has not been true, since what came before the phase is not known. Bridges "
                 "short gaps, such as a target flickering out of view; `not recently(c, 5 s)` "
                 "reads \"c has been false for 5 s\".", 2, 2),
        Function("abs", "abs(x) -> same as x", "The magnitude of a number.", 1, 1),
        Function("min", "min(a, b, ...) -> same as a", "The least of two or more numbers of one "
                 "dimension.", 2, 8),
        Function("max", "max(a, b, ...) -> same as a", "The greatest of two or more numbers of "
                 "one dimension.", 2, 8),
    )
}

_COMPARE_OPS: dict[type[ast.cmpop], tuple[str, Callable[[Any, Any], bool]]] = {
    ast.Lt: ("<", operator.lt),
    ast.LtE: ("<=", operator.le),
    ast.Gt: (">", operator.gt),
    ast.GtE: (">=", operator.ge),
    ast.Eq: ("==", operator.eq),
    ast.NotEq: ("!=", operator.ne),
}
#: Each comparison of the guard language by its symbol, as the validator evaluates it.
COMPARISONS: dict[str, Callable[[Any, Any], bool]] = dict(_COMPARE_OPS.values())
_FLIPPED = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
_FORBIDDEN_NODES: dict[type[ast.AST], str] = {
    ast.Lambda: "lambda",
    ast.IfExp: "a conditional expression (x if c else y); use and/or",
    ast.ListComp: "a comprehension",
    ast.SetComp: "a comprehension",
    ast.DictComp: "a comprehension",
    ast.GeneratorExp: "a generator expression",
    ast.Subscript: "indexing",
    ast.Starred: "star arguments",
    ast.NamedExpr: "assignment (:=)",
    ast.List: "a list",
    ast.Tuple: "a tuple",
    ast.Set: "a set",
    ast.Dict: "a dictionary",
    ast.JoinedStr: "an f-string",
    ast.Await: "await",
    ast.Yield: "yield",
    ast.YieldFrom: "yield",
    ast.Slice: "a slice",
}


# ---------------------------------------------------------------------------------------------
# Compiled guards


class _Temporal:
    """History of one held()/recently() call in one run of one guard."""

    __slots__ = ("first", "last_true", "since", "value")

    def __init__(self) -> None:
        self.first: float | None = None  # the first tick since the phase was entered
        self.since: float | None = None  # held: when the condition became true
        self.last_true: float | None = None  # recently: the last tick it was true
        self.value: Value = None  # this tick's result

    def reset(self) -> None:
        self.first = self.since = self.last_true = self.value = None


class GuardState:
    """The temporal history of one guard for one run; the engine owns one per guard.

    Compiled guards are pure: everything ``held`` and ``recently`` remember lives here, so one
    loaded mission can be flown, simulated and replayed any number of times at once.
    """

    __slots__ = ("slots",)

    def __init__(self, size: int) -> None:
        self.slots = [_Temporal() for _ in range(size)]

    def reset(self) -> None:
        """Forget the history: the engine calls this when the guard's phase is entered."""
        for slot in self.slots:
            slot.reset()


class _Cell:
    """Where a guard's closures find the state of the evaluation in progress."""

    __slots__ = ("slots",)

    def __init__(self) -> None:
        self.slots: list[_Temporal] = []


_Updater = Callable[[Snapshot, "list[_Temporal]"], None]


class Guard:
    """A compiled guard.

    Call it with a :class:`Snapshot` (and the run's :class:`GuardState`) to get True, False or
    None (unknown); a transition fires only on True. The engine evaluates every guard of the
    current phase on every tick, in order, so temporal functions see every tick, and resets
    their state when the phase is entered. Without a state argument a guard uses a private
    one, which suits one-off evaluation and tests.

    Guards compare by identity: two compilations of one text are two guards.

    Attributes:
        source: The guard as the mission wrote it.
        reads: Every signal name it reads (mission constants are folded away).
        logic: The abstract form used by the validator's analysis.
        constant: The guard's value if it reads no signal at all, else None.
        temporal: How many held()/recently() calls it holds (the size of its state).
    """

    __slots__ = ("_cell", "_code", "_decisions", "_default", "_fn", "_updaters", "constant",
                 "logic", "reads", "source", "temporal")

    def __init__(self, source: str, reads: frozenset[str], logic: Logic, constant: bool | None,
                 fn: Evaluator, updaters: tuple[_Updater, ...], cell: _Cell) -> None:
        self.source = source
        self.reads = reads
        self.logic = logic
        self.constant = constant
        self.temporal = len(updaters)
        self._fn = fn
        self._updaters = updaters
        self._cell = cell
        self._default = GuardState(len(updaters))
        self._code: _Code | None = None
        # compile_decision's cache, kept on the first guard of each list it compiled: the
        # guards in the key stay alive with it, so their ids cannot be reused.
        self._decisions: dict[tuple[float, ...], tuple[tuple[Guard, ...], PhaseDecider]] = {}

    def __repr__(self) -> str:
        return f"Guard({self.source!r})"

    def new_state(self) -> GuardState:
        """A fresh history for one run of this guard."""
        return GuardState(self.temporal)

    def __call__(self, snapshot: Snapshot, state: GuardState | None = None) -> bool | None:
        """Evaluate on ``snapshot``: True, False, or None when it cannot be decided.

        Every temporal call is brought up to date first, whether or not ``and``/``or`` would
        reach it, so its history never skips a tick. Never raises.
        """
        if self._updaters:
            slots = (state or self._default).slots
            self._cell.slots = slots
            for update in self._updaters:
                update(snapshot, slots)
        result = self._fn(snapshot)
        return None if result is None else bool(result)

    def reset(self) -> None:
        """Forget the private state's history (see :meth:`GuardState.reset`)."""
        self._default.reset()

    def copy(self) -> Guard:
        """The same guard with a private history of its own, compiled no more.

        What a safety rule's guard is in each phase it covers: a guard of its own there, as if
        compiled anew, for the price of one object.
        """
        twin = Guard(self.source, self.reads, self.logic, self.constant, self._fn,
                     self._updaters, self._cell)
        twin._code = self._code
        return twin


@dataclass(frozen=True)
class _Code:
    """A guard as statements for the generated evaluator (:func:`compile_decision`).

    ``lines`` assign temporaries ``T<n>``; ``result`` is the guard's value (a temporary or a
    literal) and ``truth`` a test that it is True; ``reads`` maps each signal read to its local
    ``R<n>``, whether it is boolean, and its staleness bound. Lines that start with
    :data:`_INLINE` update ``held()`` state in place of its closure; they are used only when
    ``inlined`` (every temporal function of the guard is a ``held``), dropped otherwise.
    Every name in the text is generated here: the only things taken from the mission are
    signal names (written as ``repr`` string literals, and only names the catalogue holds)
    and numbers (``repr`` of finite floats).
    """

    lines: tuple[str, ...]
    result: str
    reads: Mapping[str, tuple[str, bool, float | None]]
    truth: str = ""
    inlined: bool = False


def _stamp_is_fresh(stamp: object, now: float, bound: float) -> bool:
    """Whether ``stamp`` is at most ``bound`` before ``now`` (false for NaN, text, None)."""
    if isinstance(stamp, bool) or not isinstance(stamp, numbers.Real):
        return False
    try:
        return now - float(stamp) <= bound
    except OverflowError:  # an integer beyond any float: no time a clock could give
        return False


def _as_number(v: object) -> Value:
    """The slow path of a numeric read: anything but a finite float."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return None
    try:
        f = float(v)
    except OverflowError:  # an integer beyond any float (10**400), as unknown as an infinity
        return None
    return f if math.isfinite(f) else None


def _divide(a: float, b: float) -> float:
    return a / b if b != 0 else math.nan


_INLINE = "@inline "

_GENERATED_GLOBALS: dict[str, object] = {
    "__builtins__": {}, "_fresh": _stamp_is_fresh, "_num": _as_number, "_div": _divide,
    "abs": abs, "min": min, "max": max, "type": type, "float": float}

#: What compile_decision makes of a phase's guards: ``decide(snapshot, states)`` is the index
#: of the first guard that is true, or None.
PhaseDecider = Callable[[Snapshot, Sequence[GuardState]], "int | None"]


def compile_decision(guards: Sequence[Guard], *, fresh_within_s: float | None = None
                     ) -> PhaseDecider:
    """One function that evaluates ``guards`` in order: the index of the first true one.

    Equivalent to calling each guard with its state (``guards[i](snapshot, states[i])``, every
    one, every tick, so temporal functions see every tick) and taking the first that returns
    True, but generated as straight-line Python over the snapshot's dictionaries: each signal
    is read and checked for staleness once for all the guards, and no closure is called per
    node. The engine runs this on every planner tick; the closures stay the reference (the
    tests hold the two equal on arbitrary snapshots).

    Args:
        guards: Compiled guards (from :func:`compile_guard`).
        fresh_within_s: The caller's promise that every value in the snapshots it passes is
            stamped, and no older than this: the staleness check of each signal whose bound
            is at least this long is then left out (it could never fail). The engine makes
            that promise for the snapshots it builds itself; None checks every stamp.

    Returns:
        ``decide(snapshot, states)`` with ``states[i]`` the :class:`GuardState` of guard i.
        The same list of guards gives the same function (compiled once).
    """
    key = (*(id(g) for g in guards), -1 if fresh_within_s is None else fresh_within_s)
    if guards:
        cached = guards[0]._decisions.get(key)
        if cached is not None:
            return cached[1]
    decide = _generate(guards, fresh_within_s)
    if guards:
        guards[0]._decisions[key] = (tuple(guards), decide)
    return decide


def _generate(guards: Sequence[Guard], fresh_within_s: float | None) -> PhaseDecider:
    reads: dict[str, tuple[str, bool, float | None]] = {}
    for g in guards:
        assert g._code is not None
        for name, (_, boolean, bound) in g._code.reads.items():
            reads.setdefault(name, (f"R{len(reads)}", boolean, bound))
    body = ["v = s.values", "st = s.stamps", "now = s.time_s"]
    updaters: dict[str, object] = {}
    for i, g in enumerate(guards):
        if g._updaters:
            body.append(f"S{i} = states[{i}].slots")
            if not g._code or not g._code.inlined:
                # The closures find a nested temporal function's state through the guard's
                # cell, as Guard.__call__ sets it: so here too.
                updaters[f"U{i}"] = g._updaters
                updaters[f"C{i}"] = g._cell
                body.append(f"C{i}.slots = S{i}")
                body.append(f"for u in U{i}: u(s, S{i})")

    def read(name: str) -> list[str]:
        var, boolean, bound = reads[name]
        key = repr(name)
        lines = []
        if bound is None or (fresh_within_s is not None and bound >= fresh_within_s):
            lines.append(f"{var} = v.get({key})")
        else:
            b = repr(float(bound))
            lines.append(f"_s = st.get({key})")
            lines.append(f"{var} = v.get({key}) if ((now - _s <= {b}) if type(_s) is float "
                         f"else _fresh(_s, now, {b})) else None")
        if boolean:
            lines.append(f"{var} = {var} if {var} is True or {var} is False else None")
        else:
            lines.append(f"{var} = {var} if type({var}) is float and {var} - {var} == 0.0 "
                         f"else (None if {var} is None else _num({var}))")
        return lines

    done: set[str] = set()

    def evaluate(i: int, g: Guard) -> list[str]:
        """Guard ``i``'s reads not made yet and its statements, in the function's names."""
        code = g._code
        assert code is not None
        local = {spec[0]: reads[n][0] for n, spec in code.reads.items()}

        def subst(text: str) -> str:
            text = re.sub(r"\bT(\d+)\b", rf"G{i}_\1", text)
            text = re.sub(r"\bR(\d+)\b", lambda m: local[m.group(0)], text)
            return re.sub(r"\bS\[", f"S{i}[", text)
        out = []
        for name in code.reads:
            if name not in done:
                done.add(name)
                out.extend(read(name))
        for line in code.lines:
            if line.startswith(_INLINE):
                if code.inlined:
                    out.append(subst(line[len(_INLINE):]))
            else:
                out.append(subst(line))
        out.append(f"if {subst(code.truth)}: return {i}")
        return out

    # A guard with held() updates its state on every tick, so it is evaluated first (its
    # test stays in its place); any other reads each signal just before the first guard that
    # needs it, so that a decision made by an early guard reads nothing more.
    early = {i: evaluate(i, g) for i, g in enumerate(guards) if g._code and g._code.inlined}
    tests = {i: lines.pop() for i, lines in early.items()}
    for lines in early.values():
        body.extend(lines)
    for i, g in enumerate(guards):
        body.extend([tests[i]] if i in early else evaluate(i, g))
    body.append("return None")
    body = _without_dead_lines(body, reads)
    source = "def decide(s, states):\n" + "".join(f"    {line}\n" for line in body)
    namespace: dict[str, object] = dict(_GENERATED_GLOBALS, **updaters)
    exec(compile(source, "<alligatr guards>", "exec"), namespace)  # only text built here (_Code)
    decide = namespace["decide"]
    decide.__doc__ = source
    return decide  # type: ignore[return-value]


_ASSIGNED = re.compile(r"^(R\d+|G\d+_\d+|_[shc]) = ")
_LOCAL = re.compile(r"\b(?:R\d+|G\d+_\d+|_[shc])\b")


def _without_dead_lines(body: list[str], reads: Mapping[str, tuple[str, bool, float | None]]
                        ) -> list[str]:
    """``body`` less the assignments nothing after them uses.

    The tests of the guards (see :func:`_truth`) read signals and comparisons directly, so
    most three-valued temporaries are never used, and the reads of a signal only ``held()``
    needed once its closure is inlined may go too. Then a boolean read's normalization (to
    True, False or None) goes when every use is ``is True`` or ``is False``, which mean the
    same of the raw value.
    """
    needed: set[str] = set()
    kept: list[str] = []
    for line in reversed(body):
        assigned = _ASSIGNED.match(line)
        if assigned is not None:
            name = assigned.group(1)
            if name not in needed:
                continue
            needed.discard(name)
            needed.update(_LOCAL.findall(line[assigned.end():]))
        else:
            needed.update(_LOCAL.findall(line))
        kept.append(line)
    kept.reverse()
    for var, boolean, _ in reads.values():
        if not boolean:
            continue
        normalize = f"{var} = {var} if {var} is True or {var} is False else None"
        if normalize not in kept:
            continue
        uses = [m for line in kept if line != normalize and not line.startswith(f"{var} = ")
                for m in re.finditer(rf"\b{var}\b(?! is True\b| is False\b)", line)]
        if not uses:
            kept.remove(normalize)
    return kept


@dataclass
class _Node:
    type: GType
    fn: Evaluator
    offset: int
    const: Value = None
    is_const: bool = False
    bare: bool = False  # a plain number literal written without a unit
    signal: str | None = None
    logic: Logic | None = None
    code: str = ""  # the node's value in the generated evaluator: a local's name or a literal
    # Python tests, in the generated evaluator, that the node's (three-valued) value is True
    # and that it is False; empty: derived from ``code`` (see _truth and _falsity).
    truth: str = ""
    falsity: str = ""


_UNSIGNED_NUMBER = re.compile(r"(?<![\w.])(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_PRIVATE_NAME = re.compile(r"(?<!\w)_\w*")
_FORBIDDEN_CHARS = {
    "'": "text literals are not part of the guard language",
    '"': "text literals are not part of the guard language",
    "#": "'#' would start a comment and silently drop the rest of the guard",
    "\\": "backslashes are not part of the guard language",
    ";": "a guard is one expression",
    "`": "backticks are not part of the guard language",
    "@": "'@' is not an operator of the guard language",
    "{": "braces are not part of the guard language",
    "}": "braces are not part of the guard language",
    "[": "brackets are not part of the guard language",
    "]": "brackets are not part of the guard language",
}


_FORBIDDEN_RE = re.compile("[" + re.escape("".join(_FORBIDDEN_CHARS)) + "]")


def _placeholder(index: int, width: int) -> str:
    digits = "0123456789abcdefghijklmnopqrstuvwxyz"
    text = ""
    n = index
    while True:
        text = digits[n % 36] + text
        n //= 36
        if n == 0:
            break
    name = "_" + text
    if len(name) > width:
        raise GuardError("E305", "too many quantities in one guard", "split the guard", 0)
    return name + "_" * (width - len(name))


def _prepare(text: str) -> tuple[str, dict[str, tuple[float, Dimension, int]]]:
    """Check the raw text and replace each quantity by a placeholder name.

    Each placeholder has the length of the quantity it replaces, so that every column of the
    parsed expression is a column of the original.
    """
    if not text.strip():
        raise GuardError("E300", "empty guard", "write a condition, such as drone.in_bounds")
    if len(text) > MAX_GUARD_CHARS:
        raise GuardError("E305", f"guard is {len(text)} characters long; the limit is "
                         f"{MAX_GUARD_CHARS}", "split the logic across phases or transitions")
    forbidden = _FORBIDDEN_RE.search(text)
    if forbidden:
        ch = forbidden.group(0)
        raise GuardError("E304", f"character {ch!r} is not allowed here", _FORBIDDEN_CHARS[ch],
                         forbidden.start())
    depth = 0
    for i, ch in enumerate(text if text.count("(") > MAX_NESTING else ""):
        if ch == "(":
            depth += 1
            if depth > MAX_NESTING:
                raise GuardError("E305", f"parentheses nest deeper than {MAX_NESTING} levels",
                                 "simplify the expression", i)
        elif ch == ")":
            depth -= 1
    m = _PRIVATE_NAME.search(text)
    if m:
        raise GuardError("E304", f"name {m.group(0)!r} is not allowed: names starting with '_' "
                         "are private", "use a signal from docs/guards.md", m.start())
    out: list[str] = []
    quantities: dict[str, tuple[float, Dimension, int]] = {}
    pos = 0
    for m in _UNSIGNED_NUMBER.finditer(text):
        if len(m.group(0)) > MAX_NUMBER_CHARS:
            raise GuardError("E305", "number literal is too long",
                             f"numbers are limited to magnitudes of {MAX_MAGNITUDE:g}", m.start())
        unit_match = UNIT_AFTER_NUMBER_RE.match(text, m.end())
        if not unit_match:
            continue
        try:
            number = float(m.group(0))
        except (ValueError, OverflowError):
            continue
        factor, dim = UNITS[unit_match.group(1)]
        if not math.isfinite(number) or max(abs(number), abs(number * factor)) > MAX_MAGNITUDE:
            raise GuardError("E305", f"{m.group(0)} is too large",
                             f"magnitudes up to {MAX_MAGNITUDE:g} are allowed", m.start())
        span_end = unit_match.end()
        name = _placeholder(len(quantities), span_end - m.start())
        quantities[name] = (number * factor, dim, m.start())
        out.append(text[pos:m.start()])
        out.append(name)
        pos = span_end
    out.append(text[pos:])
    prepared = "".join(out)
    for i, ch in enumerate("" if prepared.isascii() else prepared):
        if ord(ch) > 127:
            raise GuardError("E304", f"character {ch!r} is not allowed here",
                             "guards are written in plain ASCII, apart from units such as m/s²",
                             i)
    return prepared.replace("\n", " ").replace("\r", " ").replace("\t", " "), quantities


def _count_nodes(tree: ast.AST) -> int:
    """The nodes of ``tree``, as :func:`ast.walk` finds them (and nearly twice as fast)."""
    count = 0
    stack = [tree]
    while stack:
        node = stack.pop()
        count += 1
        for name in node._fields:
            value = getattr(node, name, None)
            if isinstance(value, ast.AST):
                stack.append(value)
            elif isinstance(value, list):
                stack.extend(item for item in value if isinstance(item, ast.AST))
    return count


def compile_guard(text: str, table: SignalTable) -> Guard:
    """Compile ``text`` against the mission's signal table.

    Raises:
        GuardError: The guard is malformed, reads an unknown name, calls a function outside
            :data:`FUNCTIONS`, is ill-typed, mixes units, is not a boolean or is too large.
            Nothing else is raised, whatever the text.
    """
    try:
        return _Compiler(text, table).compile()
    except GuardError:
        raise
    except (RecursionError, MemoryError, ValueError, OverflowError) as exc:
        # ast.parse itself may give up on pathological input; it is still the user's guard.
        raise GuardError("E305", f"guard is too complex to parse ({type(exc).__name__})",
                         "simplify the expression") from None


class _Compiler:
    def __init__(self, text: str, table: SignalTable) -> None:
        self.text = text
        self.table = table
        self.lead = 0  # white space before the guard, which offsets into the parsed text skip
        self.reads: set[str] = set()
        self.updaters: list[_Updater] = []
        self.cell = _Cell()
        self.quantities: dict[str, tuple[float, Dimension, int]] = {}
        self.src = text
        # The generated evaluator (see compile_decision): statements over temporaries T<n>,
        # signal reads R<n> and temporal slots S[k].
        self.lines: list[str] = []
        self.read_specs: dict[str, tuple[str, bool, float | None]] = {}
        self.closure_updaters = False  # a temporal function the generated code cannot inline

    @staticmethod
    def unknown(nodes: Sequence[_Node]) -> str:
        """The generated test that some of ``nodes`` is unknown (constants never are)."""
        tests = [f"{n.code} is None" for n in nodes if not n.is_const]
        return " or ".join(tests) if tests else "False"

    def tmp(self, expression: str) -> str:
        """A new temporary holding ``expression``; its name."""
        name = f"T{len(self.lines)}"
        self.lines.append(f"{name} = {expression}")
        return name

    def compile(self) -> Guard:
        prepared, self.quantities = _prepare(self.text)
        # ast rejects leading white space ("unexpected indent"): parse without it and shift
        # every reported offset back.
        lead = self.lead = len(prepared) - len(prepared.lstrip())
        self.src = self.text[lead:]
        try:
            return self.compile_body(prepared[lead:])
        except GuardError as exc:
            exc.offset += lead
            raise

    def compile_body(self, prepared: str) -> Guard:
        self.quantities = {k: (v, d, o - (len(self.text) - len(self.src)))
                           for k, (v, d, o) in self.quantities.items()}
        try:
            with warnings.catch_warnings():
                # "invalid decimal literal" and the like are warnings to Python, errors here.
                warnings.simplefilter("error", SyntaxWarning)
                tree = ast.parse(prepared, mode="eval")
        except SyntaxError as exc:
            msg = (exc.msg or "invalid syntax").replace("'(' was never closed",
                                                        "'(' is never closed")
            if not exc.offset:  # Python reports the end of input as offset 0
                offset = len(prepared.rstrip())
                msg = "guard ends unexpectedly" if msg == "invalid syntax" else msg
            else:
                offset = exc.offset - 1
            raise GuardError("E300", f"guard syntax: {msg}", _syntax_hint(self.text, msg),
                             min(offset, len(self.src))) from None
        # No character makes more than two nodes (`-a`, `a<b`), so only a long guard is counted.
        count = 0 if 2 * len(prepared) + 1 <= MAX_AST_NODES else _count_nodes(tree)
        if count > MAX_AST_NODES:
            raise GuardError("E305", f"guard has {count} parts; the limit is {MAX_AST_NODES}",
                             "split the logic across phases or transitions")
        node = self.visit(tree.body, 0)
        if not isinstance(node.type, BoolType):
            raise GuardError("E303", f"guard is {_a(node.type)}, not a condition",
                             "compare it with something, such as drone.altitude >= 30 ft",
                             node.offset)
        logic = node.logic or Logic("const", value=bool(node.const))
        constant = bool(node.const) if node.is_const and node.const is not None else None
        guard = Guard(self.text, frozenset(self.reads), logic, constant, node.fn,
                      tuple(self.updaters), self.cell)
        guard._code = _Code(tuple(self.lines), node.code, dict(self.read_specs), _truth(node),
                            bool(self.updaters) and not self.closure_updaters)
        return guard

    # -- dispatch ------------------------------------------------------------------------

    def visit(self, node: ast.expr, depth: int) -> _Node:
        if depth > MAX_NESTING:
            raise GuardError("E305", f"expression nests deeper than {MAX_NESTING} levels",
                             "simplify the expression", node.col_offset)
        what = _FORBIDDEN_NODES.get(type(node))  # (ast.parse makes no subclasses of them)
        if what is not None:
            raise GuardError("E304", f"{what} is not allowed in a guard",
                             "guards are comparisons, and/or/not and the functions in "
                             "docs/guards.md", node.col_offset)
        if isinstance(node, ast.BoolOp):
            return self.bool_op(node, depth)
        if isinstance(node, ast.UnaryOp):
            return self.unary(node, depth)
        if isinstance(node, ast.Compare):
            return self.compare(node, depth)
        if isinstance(node, ast.BinOp):
            return self.bin_op(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, (ast.Name, ast.Attribute)):
            return self.name(node)
        if isinstance(node, ast.Constant):
            return self.constant(node)
        raise GuardError("E304", f"{type(node).__name__} is not allowed in a guard",
                         "guards are comparisons, and/or/not and the functions in docs/guards.md",
                         getattr(node, "col_offset", 0))

    # -- leaves --------------------------------------------------------------------------

    def constant(self, node: ast.Constant) -> _Node:
        value = node.value
        if isinstance(value, bool):
            return _const(BOOL, value, node.col_offset)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if abs(value) > MAX_MAGNITUDE or not math.isfinite(float(value)):
                raise GuardError("E305", "number is too large",
                                 f"magnitudes up to {MAX_MAGNITUDE:g} are allowed",
                                 node.col_offset)
            out = _const(NumType(NUMBER), float(value), node.col_offset)
            out.bare = True
            return out
        what = "text" if isinstance(value, str) else type(value).__name__
        raise GuardError("E304", f"{what} literals are not allowed in a guard",
                         "guards compare numbers with units and conditions", node.col_offset)

    def name(self, node: ast.Name | ast.Attribute) -> _Node:
        parts: list[str] = []
        cur: ast.expr = node
        while isinstance(cur, ast.Attribute):
            parts.append(cur.attr)
            cur = cur.value
        if not isinstance(cur, ast.Name):
            raise GuardError("E304", "attributes may be read only from signal names",
                             "write a signal name such as focus.speed", node.col_offset)
        parts.append(cur.id)
        dotted = ".".join(reversed(parts))
        for part in parts:
            if part.startswith("_"):
                if part in self.quantities and len(parts) == 1:
                    value, dim, offset = self.quantities[part]
                    return _const(NumType(dim), value, offset)
                if part in self.quantities:
                    raise GuardError("E304", "attributes may be read only from signal names",
                                     "a quantity such as 5 m has no attributes",
                                     node.col_offset)
                raise GuardError("E304", f"name {part!r} is not allowed: names starting with '_' "
                                 "are private", "use a signal from docs/guards.md",
                                 node.col_offset)
        if dotted in ("true", "True"):
            return _const(BOOL, True, node.col_offset)
        if dotted in ("false", "False"):
            return _const(BOOL, False, node.col_offset)
        entry = self.table.get(dotted)
        if entry is None:
            if dotted in FUNCTIONS:
                raise GuardError("E306", f"{dotted} is a function", f"call it: "
                                 f"{FUNCTIONS[dotted].signature}", node.col_offset)
            if self.table.is_prefix(dotted):
                fields = ", ".join(n.split(".")[-1] for n in self.table.fields_of(dotted)[:8])
                raise GuardError("E301", f"{dotted!r} is a group of signals, not a signal",
                                 f"pick one: {dotted}.{{{fields}}}", node.col_offset)
            close = self.table.suggest(dotted)
            hint = f"did you mean {close!r}?" if close else "signals are listed in docs/guards.md"
            raise GuardError("E301", f"unknown name {dotted!r}", hint, node.col_offset)
        if entry.is_constant:
            assert entry.constant is not None
            return _const(entry.type, entry.constant, node.col_offset)
        self.reads.add(dotted)
        assert entry.signal is not None
        read = _reader(dotted, entry.type, entry.signal.stale_after_s)
        logic = Logic("atom", atom=Atom(dotted, signal=dotted)) if entry.type == BOOL else None
        spec = self.read_specs.setdefault(dotted, (f"R{len(self.read_specs)}",
                                                   isinstance(entry.type, BoolType),
                                                   entry.signal.stale_after_s))
        return _Node(entry.type, read, node.col_offset, signal=dotted, logic=logic,
                     code=spec[0])

    # -- boolean structure ---------------------------------------------------------------

    def bool_op(self, node: ast.BoolOp, depth: int) -> _Node:
        parts = [self.visit(v, depth + 1) for v in node.values]
        for p in parts:
            self.expect_bool(p, "and" if isinstance(node.op, ast.And) else "or")
        fns = tuple(p.fn for p in parts)
        logic_parts = [p.logic or Logic("const", value=bool(p.const)) for p in parts]
        if isinstance(node.op, ast.And):
            def fn(s: Snapshot) -> Value:
                unknown = False
                for f in fns:
                    v = f(s)
                    if v is None:
                        unknown = True
                    elif not v:
                        return False
                return None if unknown else True
            logic = _and(logic_parts)
            folded = _fold_kleene([p for p in parts if p.is_const], all_true=True)
        else:
            def fn(s: Snapshot) -> Value:
                unknown = False
                for f in fns:
                    v = f(s)
                    if v is None:
                        unknown = True
                    elif v:
                        return True
                return None if unknown else False
            logic = _or(logic_parts)
            folded = _fold_kleene([p for p in parts if p.is_const], all_true=False)
        if all(p.is_const for p in parts):
            return _const(BOOL, folded, parts[0].offset, logic=logic)
        codes = [p.code for p in parts]
        decisive, other = ("False", "True") if isinstance(node.op, ast.And) else ("True", "False")
        code = self.tmp(f"{decisive} if ({' or '.join(f'{c} is {decisive}' for c in codes)}) "
                        f"else (None if ({self.unknown(parts)}) else {other})")
        # Kleene: `a and b` is True when both are, False when either is; `or` the dual.
        trues, falses = [_truth(p) for p in parts], [_falsity(p) for p in parts]
        if isinstance(node.op, ast.And):
            truth, falsity = " and ".join(trues), " or ".join(falses)
        else:
            truth, falsity = " or ".join(trues), " and ".join(falses)
        return _Node(BOOL, fn, parts[0].offset, logic=logic, code=code, truth=f"({truth})",
                     falsity=f"({falsity})")

    def unary(self, node: ast.UnaryOp, depth: int) -> _Node:
        inner = self.visit(node.operand, depth + 1)
        if isinstance(node.op, ast.Not):
            self.expect_bool(inner, "not")
            f = inner.fn

            def fn(s: Snapshot) -> Value:
                v = f(s)
                return None if v is None else not v
            logic = Logic("not", (inner.logic or Logic("const", value=bool(inner.const)),))
            if inner.is_const:
                return _const(BOOL, not inner.const, node.col_offset, logic=logic)
            code = self.tmp(f"None if {inner.code} is None else (not {inner.code})")
            return _Node(BOOL, fn, node.col_offset, logic=logic, code=code,
                         truth=_falsity(inner), falsity=_truth(inner))
        if isinstance(node.op, (ast.USub, ast.UAdd)):
            self.expect_number(inner, "-" if isinstance(node.op, ast.USub) else "+")
            sign = -1.0 if isinstance(node.op, ast.USub) else 1.0
            g = inner.fn

            def neg(s: Snapshot) -> Value:
                v = g(s)
                return None if v is None else sign * float(v)
            if inner.is_const:
                out = _const(inner.type, sign * float(inner.const or 0.0), node.col_offset)
                out.bare = inner.bare
                return out
            code = self.tmp(f"None if {inner.code} is None else ({sign!r} * {inner.code})")
            return _Node(inner.type, neg, node.col_offset, code=code)
        raise GuardError("E304", "operator ~ is not allowed in a guard", "use not",
                         node.col_offset)

    def expect_bool(self, node: _Node, op: str) -> None:
        if not isinstance(node.type, BoolType):
            raise GuardError("E302", f"'{op}' needs conditions, but this is {_a(node.type)}",
                             "compare the value with something, such as x > 0 m", node.offset)

    def expect_number(self, node: _Node, op: str) -> None:
        if not isinstance(node.type, NumType):
            raise GuardError("E302", f"'{op}' needs numbers, but this is a condition",
                             "use and/or/not to combine conditions", node.offset)

    # -- comparisons and arithmetic ----------------------------------------------------

    def compare(self, node: ast.Compare, depth: int) -> _Node:
        operands = [self.visit(node.left, depth + 1)]
        operands += [self.visit(c, depth + 1) for c in node.comparators]
        pairs: list[_Node] = []
        for i, op in enumerate(node.ops):
            left, right = operands[i], operands[i + 1]
            kind = type(op)
            if kind not in _COMPARE_OPS:
                what = {ast.In: "in", ast.NotIn: "not in", ast.Is: "is", ast.IsNot: "is not"}
                raise GuardError("E304", f"operator '{what.get(kind, '?')}' is not allowed in a "
                                 "guard", "compare with <, <=, >, >=, == or !=", right.offset)
            source = node.left if i == 0 else node.comparators[i - 1]
            key = " ".join(self.src[source.col_offset:node.comparators[i].end_col_offset or 0]
                           .split())
            pairs.append(self.compare_pair(left, _COMPARE_OPS[kind], right, key))
        if len(pairs) == 1:
            return pairs[0]
        fns = tuple(p.fn for p in pairs)

        def chained(s: Snapshot) -> Value:
            unknown = False
            for f in fns:
                v = f(s)
                if v is None:
                    unknown = True
                elif not v:
                    return False
            return None if unknown else True
        logic = _and([p.logic or Logic("const", value=bool(p.const)) for p in pairs])
        if all(p.is_const for p in pairs):
            return _const(BOOL, all(bool(p.const) for p in pairs), operands[0].offset, logic)
        codes = [p.code for p in pairs]
        code = self.tmp(f"False if ({' or '.join(f'{c} is False' for c in codes)}) else "
                        f"(None if ({self.unknown(pairs)}) else True)")
        return _Node(BOOL, chained, operands[0].offset, logic=logic, code=code,
                     truth=f"({' and '.join(_truth(p) for p in pairs)})",
                     falsity=f"({' or '.join(_falsity(p) for p in pairs)})")

    def compare_pair(self, left: _Node, op: tuple[str, Callable[[Any, Any], bool]],
                     right: _Node, key: str) -> _Node:
        symbol, func = op
        if isinstance(left.type, BoolType) or isinstance(right.type, BoolType):
            if not (isinstance(left.type, BoolType) and isinstance(right.type, BoolType)):
                num = right if isinstance(left.type, BoolType) else left
                raise GuardError("E302", f"cannot compare a condition with {_a(num.type)}",
                                 "compare numbers with numbers; use the condition on its own "
                                 "or with not", num.offset)
            if symbol not in ("==", "!="):
                raise GuardError("E302", f"conditions have no order; '{symbol}' needs numbers",
                                 "use == or !=, or and/or/not", right.offset)
        else:
            self.check_dims(left, right, symbol)
        lf, rf = left.fn, right.fn

        def fn(s: Snapshot) -> Value:
            a = lf(s)
            if a is None:
                return None
            b = rf(s)
            if b is None:
                return None
            return func(a, b)
        if left.is_const and right.is_const:
            return _const(BOOL, func(left.const, right.const), left.offset)
        logic = self.bool_compare_logic(left, symbol, right) or Logic(
            "atom", atom=self.atom_for(left, symbol, right, key))
        a, b = left.code, right.code
        code = self.tmp(f"None if {self.unknown([left, right])} else ({a} {symbol} {b})")
        known = " and ".join(f"{n.code} is not None" for n in (left, right) if not n.is_const)
        return _Node(BOOL, fn, left.offset, logic=logic, code=code,
                     truth=f"({known} and ({a} {symbol} {b}))",
                     falsity=f"({known} and not ({a} {symbol} {b}))")

    def bool_compare_logic(self, left: _Node, symbol: str, right: _Node) -> Logic | None:
        """``x == true`` is x itself, ``x == false`` and ``x != true`` are not x."""
        for sig, const in ((left, right), (right, left)):
            if sig.logic is not None and const.is_const and isinstance(const.const, bool):
                positive = const.const == (symbol == "==")
                return sig.logic if positive else Logic("not", (sig.logic,))
        return None

    def atom_for(self, left: _Node, symbol: str, right: _Node, key: str) -> Atom:
        if left.signal and right.is_const and isinstance(right.const, float):
            return Atom(f"{left.signal} {symbol} {right.const!r}", left.signal, symbol,
                        right.const, key, self.lead + left.offset)
        if right.signal and left.is_const and isinstance(left.const, float):
            flipped = _FLIPPED[symbol]
            return Atom(f"{right.signal} {flipped} {left.const!r}", right.signal, flipped,
                        left.const, key, self.lead + left.offset)
        # Anything else is opaque; the same text in two guards is the same condition.
        return Atom(key, text=key, offset=self.lead + left.offset)

    def check_dims(self, left: _Node, right: _Node, what: str) -> None:
        assert isinstance(left.type, NumType)
        assert isinstance(right.type, NumType)
        if left.type.dim == right.type.dim:
            return
        for bare, other in ((left, right), (right, left)):
            if bare.bare and bare.type == NumType(NUMBER):
                if bare.const == 0.0:
                    return  # zero needs no unit
                assert isinstance(other.type, NumType)
                raise GuardError("E302", f"{_fmt(bare.const)} has no unit, but it is compared "
                                 f"with {_a(other.type)}",
                                 f"write the unit: {_fmt(bare.const)} "
                                 f"{example_for(other.type.dim).split(', ')[0]}"
                                 f" (units: {example_for(other.type.dim)})", bare.offset)
        raise GuardError("E302", f"'{what}' mixes {_a(left.type)} with {_a(right.type)}",
                         "both sides need the same kind of unit", right.offset)

    def bin_op(self, node: ast.BinOp, depth: int) -> _Node:
        left = self.visit(node.left, depth + 1)
        right = self.visit(node.right, depth + 1)
        ops: dict[type[ast.operator], str] = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*",
                                              ast.Div: "/"}
        kind = type(node.op)
        if kind not in ops:
            symbol = {ast.Pow: "**", ast.Mod: "%", ast.FloorDiv: "//", ast.BitAnd: "&",
                      ast.BitOr: "|", ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>",
                      ast.MatMult: "@"}.get(kind, "?")
            raise GuardError("E304", f"operator {symbol} is not allowed in a guard",
                             "guards use + - * / and comparisons", right.offset)
        symbol = ops[kind]
        self.expect_number(left, symbol)
        self.expect_number(right, symbol)
        assert isinstance(left.type, NumType)
        assert isinstance(right.type, NumType)
        if symbol in "+-":
            self.check_dims(left, right, symbol)
            dim = left.type.dim if not left.bare or left.const != 0.0 else right.type.dim
            func: Callable[[float, float], float] = operator.add if symbol == "+" else operator.sub
        elif symbol == "*":
            dim = left.type.dim * right.type.dim
            func = operator.mul
        else:
            dim = left.type.dim / right.type.dim
            func = _divide
            if right.is_const and right.const == 0.0:
                # A quotient that is never a number leaves its comparison unknown for ever.
                raise GuardError("E307", "division by zero: the divisor is always 0",
                                 "divide by a quantity that is not zero", right.offset)
        lf, rf = left.fn, right.fn

        def fn(s: Snapshot) -> Value:
            a = lf(s)
            if a is None:
                return None
            b = rf(s)
            if b is None:
                return None
            r = func(float(a), float(b))
            return r if math.isfinite(r) else None
        if left.is_const and right.is_const:
            value = func(float(left.const or 0.0), float(right.const or 0.0))
            if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
                raise GuardError("E305", "arithmetic on constants overflows",
                                 f"magnitudes up to {MAX_MAGNITUDE:g} are allowed", left.offset)
            out = _const(NumType(dim), value, left.offset)
            out.bare = left.bare and right.bare
            return out
        a, b = left.code, right.code
        raw = f"_div({a}, {b})" if symbol == "/" else f"{a} {symbol} {b}"
        t = self.tmp(f"None if {self.unknown([left, right])} else ({raw})")
        code = self.tmp(f"{t} if {t} is None or {t} - {t} == 0.0 else None")  # finite only
        return _Node(NumType(dim), fn, left.offset, code=code)

    # -- calls ---------------------------------------------------------------------------

    def call(self, node: ast.Call, depth: int) -> _Node:
        if not isinstance(node.func, ast.Name):
            raise GuardError("E304", "only the guard language's functions may be called",
                             "functions: " + ", ".join(FUNCTIONS), node.col_offset)
        name = node.func.id
        if name in self.quantities:
            raise GuardError("E304", "a quantity cannot be called",
                             "write an operator between a quantity and a parenthesis, such as "
                             "5 m * (...)", node.col_offset)
        if name.startswith("_"):
            raise GuardError("E304", f"name {name!r} is not allowed: names starting with '_' "
                             "are private", "functions: " + ", ".join(FUNCTIONS), node.col_offset)
        func = FUNCTIONS.get(name)
        if func is None:
            close = difflib.get_close_matches(name, list(FUNCTIONS), n=1)
            hint = f"did you mean {close[0]!r}?" if close else "functions: " + ", ".join(FUNCTIONS)
            raise GuardError("E306", f"unknown function {name!r}", hint, node.col_offset)
        if node.keywords:
            raise GuardError("E304", f"{name}() takes its arguments by position",
                             func.signature, node.keywords[0].value.col_offset)
        n = len(node.args)
        if not func.min_args <= n <= func.max_args:
            want = (str(func.min_args) if func.min_args == func.max_args
                    else f"{func.min_args} to {func.max_args}")
            raise GuardError("E306", f"{name}() takes {want} arguments, not {n}", func.signature,
                             node.col_offset)
        args = [self.visit(a, depth + 1) for a in node.args]
        if name in ("held", "recently"):
            return self.temporal_call(name, args, node)
        for a in args:
            self.expect_number(a, name + "()")
        if name == "abs":
            a = args[0]
            g = a.fn

            def absolute(s: Snapshot) -> Value:
                v = g(s)
                return None if v is None else abs(float(v))
            if a.is_const:
                out = _const(a.type, abs(float(a.const or 0.0)), node.col_offset)
                out.bare = a.bare
                return out
            code = self.tmp(f"None if {a.code} is None else abs({a.code})")
            return _Node(a.type, absolute, node.col_offset, code=code)
        first = args[0]
        for other in args[1:]:
            self.check_dims(first, other, name + "()")
        pick = min if name == "min" else max
        fns = tuple(a.fn for a in args)
        dim_type = next((a.type for a in args if not a.bare), first.type)

        def extreme(s: Snapshot) -> Value:
            values = []
            for f in fns:
                v = f(s)
                if v is None:
                    return None
                values.append(float(v))
            return pick(values)
        if all(a.is_const for a in args):
            return _const(dim_type, pick(float(a.const or 0.0) for a in args), node.col_offset)
        codes = [a.code for a in args]
        code = self.tmp(f"None if ({self.unknown(args)}) else {name}({', '.join(codes)})")
        return _Node(dim_type, extreme, node.col_offset, code=code)

    def temporal_call(self, name: str, args: list[_Node], node: ast.Call) -> _Node:
        cond, duration = args
        self.expect_bool(cond, name + "()")
        if duration.type != NumType(TIME):
            if duration.bare:
                raise GuardError("E302", f"{name}() needs a duration with a unit",
                                 f"write {_fmt(duration.const)} s", duration.offset)
            raise GuardError("E302", f"{name}() needs a duration, not {_a(duration.type)}",
                             FUNCTIONS[name].signature, duration.offset)
        if not duration.is_const:
            raise GuardError("E302", f"{name}()'s duration must be a constant",
                             "write a time such as 3 s, or a mission setting", duration.offset)
        hold_s = float(duration.const or 0.0)
        if hold_s <= 0:
            raise GuardError("E302", f"{name}()'s duration must be positive",
                             "write a time such as 3 s", duration.offset)
        k = len(self.updaters)
        cell = self.cell
        c = cond.fn
        text = " ".join(self.src[node.col_offset:node.end_col_offset or 0].split())

        def value(s: Snapshot) -> Value:
            return cell.slots[k].value

        if name == "held":
            def update_held(s: Snapshot, slots: list[_Temporal]) -> None:
                t = slots[k]
                v = c(s)
                if not v:
                    t.since = None
                    t.value = None if v is None else False
                    return
                if t.since is None:
                    t.since = s.time_s
                t.value = s.time_s - t.since >= hold_s
            self.updaters.append(update_held)
            # The same update as statements of the generated evaluator (see _Code).
            self.lines += [f"{_INLINE}_h = S[{k}]", f"{_INLINE}_c = {_truth(cond)}",
                           f"{_INLINE}_h.since = (now if _h.since is None else _h.since) "
                           "if _c else None",
                           f"{_INLINE}_h.value = (now - _h.since >= {hold_s!r}) if _c else "
                           f"(False if {_falsity(cond)} else None)"]
            # held(c, d) is true only while c is, and only once c has lasted d, which takes
            # the phase at least d: the analysis sees c, a warm-up of its own, and that.
            warm = Logic("atom", atom=Atom(f"warm-up of {text}"))
            lasted = Logic("atom", atom=Atom(f"phase.elapsed >= {hold_s!r}", "phase.elapsed",
                                             ">=", hold_s, text, self.lead + node.col_offset,
                                             name))
            logic = _and([cond.logic or Logic("const", value=bool(cond.const)), warm, lasted])
            return _Node(BOOL, value, node.col_offset, logic=logic, code=self.tmp(f"S[{k}].value"))

        def update_recently(s: Snapshot, slots: list[_Temporal]) -> None:
            t = slots[k]
            if t.first is None:
                t.first = s.time_s
            v = c(s)
            if v:
                t.last_true = s.time_s
                t.value = True
            elif t.last_true is not None and s.time_s - t.last_true <= hold_s:
                t.value = True
            elif v is None or s.time_s - t.first < hold_s:
                # Unknown now, or the phase is younger than the window: whether the condition
                # was true within it cannot be known.
                t.value = None
            else:
                t.value = False
        self.updaters.append(update_recently)
        self.closure_updaters = True
        return _Node(BOOL, value, node.col_offset, logic=Logic("atom", atom=Atom(text)),
                     code=self.tmp(f"S[{k}].value"))


def _reader(name: str, gtype: GType, stale_after_s: float | None) -> Evaluator:
    """A closure reading one signal.

    A value of the wrong kind for the signal (text, an array, a number for a boolean, a
    boolean for a number, NaN, an infinity) is unknown; so is a value that can go stale and
    has no stamp, or a stamp older than ``stale_after_s``.
    """
    boolean = isinstance(gtype, BoolType)
    isfinite = math.isfinite
    number = _as_number

    # Four specialised closures (boolean or number, staleness or not), each with the common
    # case inline: this runs for every read of every guard on every tick.
    if stale_after_s is None:
        if boolean:
            def read_bool(s: Snapshot) -> Value:
                v = s.values.get(name)
                return v if v is True or v is False else None
            return read_bool

        def read_number(s: Snapshot) -> Value:
            v = s.values.get(name)
            if type(v) is float:
                return v if isfinite(v) else None
            return number(v)
        return read_number
    bound = stale_after_s
    fresh = _stamp_is_fresh  # the slow path, for a stamp that is not a float

    if boolean:
        def read_fresh_bool(s: Snapshot) -> Value:
            stamp = s.stamps.get(name)
            if not (s.time_s - stamp <= bound if type(stamp) is float
                    else fresh(stamp, s.time_s, bound)):
                return None
            v = s.values.get(name)
            return v if v is True or v is False else None
        return read_fresh_bool

    def read_fresh_number(s: Snapshot) -> Value:
        stamp = s.stamps.get(name)
        if not (s.time_s - stamp <= bound if type(stamp) is float
                else fresh(stamp, s.time_s, bound)):
            return None
        v = s.values.get(name)
        if type(v) is float:
            return v if isfinite(v) else None
        return number(v)
    return read_fresh_number


def _a(gtype: GType) -> str:
    text = str(gtype)
    return ("an " if text[0] in "aeiou" else "a ") + text


def _const(gtype: GType, value: Value, offset: int, logic: Logic | None = None) -> _Node:
    def fn(s: Snapshot, _v: Value = value) -> Value:
        return _v
    if logic is None and isinstance(gtype, BoolType):
        logic = Logic("const", value=bool(value))
    code = repr(value) if isinstance(value, bool) or value is None else repr(float(value))
    return _Node(gtype, fn, offset, const=value, is_const=True, logic=logic, code=code)


def _truth(n: _Node) -> str:
    """A test that ``n`` is True, for the generated evaluator: no three-valued temporary."""
    if n.is_const:
        return "True" if n.const is True else "False"
    return n.truth or f"({n.code} is True)"


def _falsity(n: _Node) -> str:
    """A test that ``n`` is False (not unknown)."""
    if n.is_const:
        return "True" if n.const is False else "False"
    return n.falsity or f"({n.code} is False)"


def _fold_kleene(consts: list[_Node], *, all_true: bool) -> bool:
    values = [bool(c.const) for c in consts]
    return all(values) if all_true else any(values)


def _fmt(value: Value) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _syntax_hint(text: str, msg: str) -> str:
    percent = re.search(r"((?<![\w.])(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+))\s*%", text)
    if percent:
        written = percent.group(1)
        value = float(written)
        return (f"fractions are numbers from 0 to 1: write {value / 100:g} for {written} % "
                "(drone.battery < 0.2)")
    for m in re.finditer(r"[0-9](?:\s*)([A-Za-z%°][A-Za-z%°/]*)", text):
        word = m.group(1)
        if word not in UNITS and word not in ("and", "or", "not"):
            close = close_unit(word)
            if close:
                return f"{word!r} is not a unit; did you mean {close!r}?"
    if "never closed" in msg or "unmatched" in msg:
        return "check that every '(' has its ')'"
    if "=" in text and "==" not in text and re.search(r"[^<>!=]=[^=]", text):
        return "compare with ==, not ="
    if re.search(r"\b(&&|\|\|)", text) or "&&" in text or "||" in text:
        return "write and / or, not && / ||"
    if "!" in text and "!=" not in text:
        return "write not, not !"
    return "guards are expressions such as focus.coarse_time >= 60 s and not focus.lost"
