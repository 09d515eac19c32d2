"""The guard language: what a guard may say, and the rules its parts follow.

A guard is Python expression syntax with three additions: quantities (a number followed by a
unit), the temporal functions ``held`` and ``recently``, and three-valued logic. Before
:mod:`ast` sees it, :func:`prepare` checks the raw text (its size and characters) and replaces
each quantity by a placeholder name of the same length. The compiler
(:mod:`alligatr.mission.guards.compiler`) then checks the tree against the whitelist here
(:data:`FORBIDDEN_NODES`, :data:`FUNCTIONS`, :data:`COMPARE_OPS`) and every part's type and
units with the rules at the end of this module. Every failure is a :class:`GuardError`.
"""

from __future__ import annotations

import ast
import difflib
import math
import operator
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from alligatr.errors import GuardError
from alligatr.mission.signals import BoolType, GType, NumType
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

#: The value of a part of a guard: a condition's truth, a number in SI units, or None (unknown).
Value = bool | float | None


# ---------------------------------------------------------------------------------------------
# Functions and operators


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

#: The comparisons a guard may make: each operator's symbol and function.
COMPARE_OPS: dict[type[ast.cmpop], tuple[str, Callable[[Any, Any], bool]]] = {
    ast.Lt: ("<", operator.lt),
    ast.LtE: ("<=", operator.le),
    ast.Gt: (">", operator.gt),
    ast.GtE: (">=", operator.ge),
    ast.Eq: ("==", operator.eq),
    ast.NotEq: ("!=", operator.ne),
}
#: Each comparison of the guard language by its symbol, as the validator evaluates it.
COMPARISONS: dict[str, Callable[[Any, Any], bool]] = dict(COMPARE_OPS.values())
#: Each comparison with its sides swapped (``5 m < x`` says ``x > 5 m``).
FLIPPED = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
#: Python's expressions outside the guard language, named as a message names them.
FORBIDDEN_NODES: dict[type[ast.AST], str] = {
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
# The raw text: its limits and characters, and the quantities' placeholders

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


def prepare(text: str) -> tuple[str, dict[str, tuple[float, Dimension, int]]]:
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


def count_nodes(tree: ast.AST) -> int:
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


def syntax_hint(text: str, msg: str) -> str:
    """The hint of a syntax error (E300): the likeliest slip in ``text`` behind Python's ``msg``."""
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


def with_article(gtype: GType) -> str:
    """The type's name with its article, as a message says it: "a length", "an angle"."""
    text = str(gtype)
    return ("an " if text[0] in "aeiou" else "a ") + text


def as_written(value: Value) -> str:
    """A number as a guard would write it: ``3`` rather than ``3.0``."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


# ---------------------------------------------------------------------------------------------
# The type and unit rules, which the compiler applies to each part as it builds it


class Operand(Protocol):
    """What the type rules see of a part of a guard: its type, place and constant value."""

    type: GType
    offset: int  # where the part starts in the guard's text
    const: Value
    is_const: bool
    bare: bool  # a plain number literal written without a unit


def expect_bool(node: Operand, op: str) -> None:
    """Raise a GuardError (E302) unless ``node`` is a condition, as ``op`` needs."""
    if not isinstance(node.type, BoolType):
        raise GuardError("E302", f"'{op}' needs conditions, but this is {with_article(node.type)}",
                         "compare the value with something, such as x > 0 m", node.offset)


def expect_number(node: Operand, op: str) -> None:
    """Raise a GuardError (E302) unless ``node`` is a number, as ``op`` needs."""
    if not isinstance(node.type, NumType):
        raise GuardError("E302", f"'{op}' needs numbers, but this is a condition",
                         "use and/or/not to combine conditions", node.offset)


def check_dims(left: Operand, right: Operand, what: str) -> None:
    """Raise a GuardError (E302) unless two numbers have one dimension (``what`` joins them).

    A bare zero goes with any unit; any other bare number is told to write its unit.
    """
    assert isinstance(left.type, NumType)
    assert isinstance(right.type, NumType)
    if left.type.dim == right.type.dim:
        return
    for bare, other in ((left, right), (right, left)):
        if bare.bare and bare.type == NumType(NUMBER):
            if bare.const == 0.0:
                return  # zero needs no unit
            assert isinstance(other.type, NumType)
            raise GuardError("E302", f"{as_written(bare.const)} has no unit, but it is compared "
                             f"with {with_article(other.type)}",
                             f"write the unit: {as_written(bare.const)} "
                             f"{example_for(other.type.dim).split(', ')[0]}"
                             f" (units: {example_for(other.type.dim)})", bare.offset)
    raise GuardError("E302", f"'{what}' mixes {with_article(left.type)} with "
                     f"{with_article(right.type)}", "both sides need the same kind of unit",
                     right.offset)


def check_comparison(left: Operand, symbol: str, right: Operand) -> None:
    """Raise a GuardError (E302) unless ``left symbol right`` compares like with like.

    Conditions compare only with conditions, and only by ``==`` and ``!=``; numbers need one
    dimension (:func:`check_dims`).
    """
    if isinstance(left.type, BoolType) or isinstance(right.type, BoolType):
        if not (isinstance(left.type, BoolType) and isinstance(right.type, BoolType)):
            num = right if isinstance(left.type, BoolType) else left
            raise GuardError("E302", f"cannot compare a condition with {with_article(num.type)}",
                             "compare numbers with numbers; use the condition on its own "
                             "or with not", num.offset)
        if symbol not in ("==", "!="):
            raise GuardError("E302", f"conditions have no order; '{symbol}' needs numbers",
                             "use == or !=, or and/or/not", right.offset)
    else:
        check_dims(left, right, symbol)


def check_arithmetic(op: ast.operator, left: Operand, right: Operand) -> str:
    """The symbol of ``op`` (+ - * /) between two numbers.

    Raises:
        GuardError: E304 for any other operator, E302 if either side is not a number.
    """
    ops: dict[type[ast.operator], str] = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*",
                                          ast.Div: "/"}
    kind = type(op)
    if kind not in ops:
        symbol = {ast.Pow: "**", ast.Mod: "%", ast.FloorDiv: "//", ast.BitAnd: "&",
                  ast.BitOr: "|", ast.BitXor: "^", ast.LShift: "<<", ast.RShift: ">>",
                  ast.MatMult: "@"}.get(kind, "?")
        raise GuardError("E304", f"operator {symbol} is not allowed in a guard",
                         "guards use + - * / and comparisons", right.offset)
    symbol = ops[kind]
    expect_number(left, symbol)
    expect_number(right, symbol)
    return symbol


def check_call(node: ast.Call, quantities: Mapping[str, object]) -> str:
    """The name of the function ``node`` calls, one of :data:`FUNCTIONS`, with its arity checked.

    ``quantities`` are the placeholder names of the guard's quantities (see :func:`prepare`).

    Raises:
        GuardError: E304 for a call of anything else or with keywords, E306 for an unknown
            function or the wrong number of arguments.
    """
    if not isinstance(node.func, ast.Name):
        raise GuardError("E304", "only the guard language's functions may be called",
                         "functions: " + ", ".join(FUNCTIONS), node.col_offset)
    name = node.func.id
    if name in quantities:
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
    return name


def check_temporal(name: str, cond: Operand, duration: Operand) -> float:
    """The duration of ``held`` or ``recently`` (``name``), in seconds.

    Raises:
        GuardError: E302 unless ``cond`` is a condition and ``duration`` a positive constant
            time.
    """
    expect_bool(cond, name + "()")
    if duration.type != NumType(TIME):
        if duration.bare:
            raise GuardError("E302", f"{name}() needs a duration with a unit",
                             f"write {as_written(duration.const)} s", duration.offset)
        raise GuardError("E302", f"{name}() needs a duration, not {with_article(duration.type)}",
                         FUNCTIONS[name].signature, duration.offset)
    if not duration.is_const:
        raise GuardError("E302", f"{name}()'s duration must be a constant",
                         "write a time such as 3 s, or a mission setting", duration.offset)
    hold_s = float(duration.const or 0.0)
    if hold_s <= 0:
        raise GuardError("E302", f"{name}()'s duration must be positive",
                         "write a time such as 3 s", duration.offset)
    return hold_s
