"""The guard compiler: each node of a guard to its closure, its code and its abstract form.

:func:`compile_guard` parses a prepared guard (:func:`~alligatr.mission.guards.language.prepare`)
and walks the tree once, applying the language's rules to each node as it goes. Every node
becomes a :class:`~alligatr.mission.guards.nodes.Node` with, at once, a closure over a
:class:`~alligatr.mission.guards.runtime.Snapshot` (its value in Kleene's three-valued logic),
statements of the generated evaluator (see :mod:`alligatr.mission.guards.codegen`), and its
part of the guard's :class:`~alligatr.mission.guards.logic.Logic`. The visitor is one class,
a method per kind of node, and longer than most modules: each method builds a node's three
forms side by side so that they cannot drift apart.
"""

from __future__ import annotations

import ast
import math
import operator
import warnings
from collections.abc import Callable, Sequence
from typing import Any

from alligatr.errors import GuardError
from alligatr.mission.guards.language import (
    COMPARE_OPS,
    FLIPPED,
    FORBIDDEN_NODES,
    FUNCTIONS,
    MAX_AST_NODES,
    MAX_NESTING,
    Value,
    check_arithmetic,
    check_call,
    check_comparison,
    check_dims,
    check_temporal,
    count_nodes,
    expect_bool,
    expect_number,
    prepare,
    syntax_hint,
    with_article,
)
from alligatr.mission.guards.logic import Atom, Logic
from alligatr.mission.guards.nodes import Node, const_node, falsity_test, fold_kleene, truth_test
from alligatr.mission.guards.runtime import (
    INLINE,
    Cell,
    Guard,
    GuardCode,
    Snapshot,
    Updater,
    divide,
    held_update,
    reader,
    recently_update,
    temporal_value,
)
from alligatr.mission.signals import BOOL, BoolType, NumType, SignalTable
from alligatr.units import MAX_MAGNITUDE, NUMBER, Dimension


def _and(parts: Sequence[Logic]) -> Logic:
    return Logic("and", tuple(parts))


def _or(parts: Sequence[Logic]) -> Logic:
    return Logic("or", tuple(parts))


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
        self.updaters: list[Updater] = []
        self.cell = Cell()
        self.quantities: dict[str, tuple[float, Dimension, int]] = {}
        self.src = text
        # The generated evaluator (see compile_decision): statements over temporaries T<n>,
        # signal reads R<n> and temporal slots S[k].
        self.lines: list[str] = []
        self.read_specs: dict[str, tuple[str, bool, float | None]] = {}
        self.closure_updaters = False  # a temporal function the generated code cannot inline

    @staticmethod
    def unknown(nodes: Sequence[Node]) -> str:
        """The generated test that some of ``nodes`` is unknown (constants never are)."""
        tests = [f"{n.code} is None" for n in nodes if not n.is_const]
        return " or ".join(tests) if tests else "False"

    def tmp(self, expression: str) -> str:
        """A new temporary holding ``expression``; its name."""
        name = f"T{len(self.lines)}"
        self.lines.append(f"{name} = {expression}")
        return name

    def compile(self) -> Guard:
        prepared, self.quantities = prepare(self.text)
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
            raise GuardError("E300", f"guard syntax: {msg}", syntax_hint(self.text, msg),
                             min(offset, len(self.src))) from None
        # No character makes more than two nodes (`-a`, `a<b`), so only a long guard is counted.
        count = 0 if 2 * len(prepared) + 1 <= MAX_AST_NODES else count_nodes(tree)
        if count > MAX_AST_NODES:
            raise GuardError("E305", f"guard has {count} parts; the limit is {MAX_AST_NODES}",
                             "split the logic across phases or transitions")
        node = self.visit(tree.body, 0)
        if not isinstance(node.type, BoolType):
            raise GuardError("E303", f"guard is {with_article(node.type)}, not a condition",
                             "compare it with something, such as drone.altitude >= 30 ft",
                             node.offset)
        logic = node.logic or Logic("const", value=bool(node.const))
        constant = bool(node.const) if node.is_const and node.const is not None else None
        guard = Guard(self.text, frozenset(self.reads), logic, constant, node.fn,
                      tuple(self.updaters), self.cell)
        guard._code = GuardCode(tuple(self.lines), node.code, dict(self.read_specs),
                                truth_test(node), bool(self.updaters) and not self.closure_updaters)
        return guard

    # -- dispatch ------------------------------------------------------------------------

    def visit(self, node: ast.expr, depth: int) -> Node:
        if depth > MAX_NESTING:
            raise GuardError("E305", f"expression nests deeper than {MAX_NESTING} levels",
                             "simplify the expression", node.col_offset)
        what = FORBIDDEN_NODES.get(type(node))  # (ast.parse makes no subclasses of them)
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

    def constant(self, node: ast.Constant) -> Node:
        value = node.value
        if isinstance(value, bool):
            return const_node(BOOL, value, node.col_offset)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if abs(value) > MAX_MAGNITUDE or not math.isfinite(float(value)):
                raise GuardError("E305", "number is too large",
                                 f"magnitudes up to {MAX_MAGNITUDE:g} are allowed",
                                 node.col_offset)
            out = const_node(NumType(NUMBER), float(value), node.col_offset)
            out.bare = True
            return out
        what = "text" if isinstance(value, str) else type(value).__name__
        raise GuardError("E304", f"{what} literals are not allowed in a guard",
                         "guards compare numbers with units and conditions", node.col_offset)

    def name(self, node: ast.Name | ast.Attribute) -> Node:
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
                    return const_node(NumType(dim), value, offset)
                if part in self.quantities:
                    raise GuardError("E304", "attributes may be read only from signal names",
                                     "a quantity such as 5 m has no attributes",
                                     node.col_offset)
                raise GuardError("E304", f"name {part!r} is not allowed: names starting with '_' "
                                 "are private", "use a signal from docs/guards.md",
                                 node.col_offset)
        if dotted in ("true", "True"):
            return const_node(BOOL, True, node.col_offset)
        if dotted in ("false", "False"):
            return const_node(BOOL, False, node.col_offset)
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
            return const_node(entry.type, entry.constant, node.col_offset)
        self.reads.add(dotted)
        assert entry.signal is not None
        read = reader(dotted, entry.type, entry.signal.stale_after_s)
        logic = Logic("atom", atom=Atom(dotted, signal=dotted)) if entry.type == BOOL else None
        spec = self.read_specs.setdefault(dotted, (f"R{len(self.read_specs)}",
                                                   isinstance(entry.type, BoolType),
                                                   entry.signal.stale_after_s))
        return Node(entry.type, read, node.col_offset, signal=dotted, logic=logic,
                    code=spec[0])

    # -- boolean structure ---------------------------------------------------------------

    def bool_op(self, node: ast.BoolOp, depth: int) -> Node:
        parts = [self.visit(v, depth + 1) for v in node.values]
        for p in parts:
            expect_bool(p, "and" if isinstance(node.op, ast.And) else "or")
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
            folded = fold_kleene([p for p in parts if p.is_const], all_true=True)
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
            folded = fold_kleene([p for p in parts if p.is_const], all_true=False)
        if all(p.is_const for p in parts):
            return const_node(BOOL, folded, parts[0].offset, logic=logic)
        codes = [p.code for p in parts]
        decisive, other = ("False", "True") if isinstance(node.op, ast.And) else ("True", "False")
        code = self.tmp(f"{decisive} if ({' or '.join(f'{c} is {decisive}' for c in codes)}) "
                        f"else (None if ({self.unknown(parts)}) else {other})")
        # Kleene: `a and b` is True when both are, False when either is; `or` the dual.
        trues, falses = [truth_test(p) for p in parts], [falsity_test(p) for p in parts]
        if isinstance(node.op, ast.And):
            truth, falsity = " and ".join(trues), " or ".join(falses)
        else:
            truth, falsity = " or ".join(trues), " and ".join(falses)
        return Node(BOOL, fn, parts[0].offset, logic=logic, code=code, truth=f"({truth})",
                    falsity=f"({falsity})")

    def unary(self, node: ast.UnaryOp, depth: int) -> Node:
        inner = self.visit(node.operand, depth + 1)
        if isinstance(node.op, ast.Not):
            expect_bool(inner, "not")
            f = inner.fn

            def fn(s: Snapshot) -> Value:
                v = f(s)
                return None if v is None else not v
            logic = Logic("not", (inner.logic or Logic("const", value=bool(inner.const)),))
            if inner.is_const:
                return const_node(BOOL, not inner.const, node.col_offset, logic=logic)
            code = self.tmp(f"None if {inner.code} is None else (not {inner.code})")
            return Node(BOOL, fn, node.col_offset, logic=logic, code=code,
                        truth=falsity_test(inner), falsity=truth_test(inner))
        if isinstance(node.op, (ast.USub, ast.UAdd)):
            expect_number(inner, "-" if isinstance(node.op, ast.USub) else "+")
            sign = -1.0 if isinstance(node.op, ast.USub) else 1.0
            g = inner.fn

            def neg(s: Snapshot) -> Value:
                v = g(s)
                return None if v is None else sign * float(v)
            if inner.is_const:
                out = const_node(inner.type, sign * float(inner.const or 0.0), node.col_offset)
                out.bare = inner.bare
                return out
            code = self.tmp(f"None if {inner.code} is None else ({sign!r} * {inner.code})")
            return Node(inner.type, neg, node.col_offset, code=code)
        raise GuardError("E304", "operator ~ is not allowed in a guard", "use not",
                         node.col_offset)

    # -- comparisons and arithmetic ----------------------------------------------------

    def compare(self, node: ast.Compare, depth: int) -> Node:
        operands = [self.visit(node.left, depth + 1)]
        operands += [self.visit(c, depth + 1) for c in node.comparators]
        pairs: list[Node] = []
        for i, op in enumerate(node.ops):
            left, right = operands[i], operands[i + 1]
            kind = type(op)
            if kind not in COMPARE_OPS:
                what = {ast.In: "in", ast.NotIn: "not in", ast.Is: "is", ast.IsNot: "is not"}
                raise GuardError("E304", f"operator '{what.get(kind, '?')}' is not allowed in a "
                                 "guard", "compare with <, <=, >, >=, == or !=", right.offset)
            source = node.left if i == 0 else node.comparators[i - 1]
            key = " ".join(self.src[source.col_offset:node.comparators[i].end_col_offset or 0]
                           .split())
            pairs.append(self.compare_pair(left, COMPARE_OPS[kind], right, key))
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
            return const_node(BOOL, all(bool(p.const) for p in pairs), operands[0].offset, logic)
        codes = [p.code for p in pairs]
        code = self.tmp(f"False if ({' or '.join(f'{c} is False' for c in codes)}) else "
                        f"(None if ({self.unknown(pairs)}) else True)")
        return Node(BOOL, chained, operands[0].offset, logic=logic, code=code,
                    truth=f"({' and '.join(truth_test(p) for p in pairs)})",
                    falsity=f"({' or '.join(falsity_test(p) for p in pairs)})")

    def compare_pair(self, left: Node, op: tuple[str, Callable[[Any, Any], bool]],
                     right: Node, key: str) -> Node:
        symbol, func = op
        check_comparison(left, symbol, right)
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
            return const_node(BOOL, func(left.const, right.const), left.offset)
        logic = self.bool_compare_logic(left, symbol, right) or Logic(
            "atom", atom=self.atom_for(left, symbol, right, key))
        a, b = left.code, right.code
        code = self.tmp(f"None if {self.unknown([left, right])} else ({a} {symbol} {b})")
        known = " and ".join(f"{n.code} is not None" for n in (left, right) if not n.is_const)
        return Node(BOOL, fn, left.offset, logic=logic, code=code,
                    truth=f"({known} and ({a} {symbol} {b}))",
                    falsity=f"({known} and not ({a} {symbol} {b}))")

    def bool_compare_logic(self, left: Node, symbol: str, right: Node) -> Logic | None:
        """``x == true`` is x itself, ``x == false`` and ``x != true`` are not x."""
        for sig, const in ((left, right), (right, left)):
            if sig.logic is not None and const.is_const and isinstance(const.const, bool):
                positive = const.const == (symbol == "==")
                return sig.logic if positive else Logic("not", (sig.logic,))
        return None

    def atom_for(self, left: Node, symbol: str, right: Node, key: str) -> Atom:
        if left.signal and right.is_const and isinstance(right.const, float):
            return Atom(f"{left.signal} {symbol} {right.const!r}", left.signal, symbol,
                        right.const, key, self.lead + left.offset)
        if right.signal and left.is_const and isinstance(left.const, float):
            flipped = FLIPPED[symbol]
            return Atom(f"{right.signal} {flipped} {left.const!r}", right.signal, flipped,
                        left.const, key, self.lead + left.offset)
        # Anything else is opaque; the same text in two guards is the same condition.
        return Atom(key, text=key, offset=self.lead + left.offset)

    def bin_op(self, node: ast.BinOp, depth: int) -> Node:
        left = self.visit(node.left, depth + 1)
        right = self.visit(node.right, depth + 1)
        symbol = check_arithmetic(node.op, left, right)
        assert isinstance(left.type, NumType)
        assert isinstance(right.type, NumType)
        if symbol in "+-":
            check_dims(left, right, symbol)
            dim = left.type.dim if not left.bare or left.const != 0.0 else right.type.dim
            func: Callable[[float, float], float] = operator.add if symbol == "+" else operator.sub
        elif symbol == "*":
            dim = left.type.dim * right.type.dim
            func = operator.mul
        else:
            dim = left.type.dim / right.type.dim
            func = divide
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
            out = const_node(NumType(dim), value, left.offset)
            out.bare = left.bare and right.bare
            return out
        a, b = left.code, right.code
        raw = f"_div({a}, {b})" if symbol == "/" else f"{a} {symbol} {b}"
        t = self.tmp(f"None if {self.unknown([left, right])} else ({raw})")
        code = self.tmp(f"{t} if {t} is None or {t} - {t} == 0.0 else None")  # finite only
        return Node(NumType(dim), fn, left.offset, code=code)

    # -- calls ---------------------------------------------------------------------------

    def call(self, node: ast.Call, depth: int) -> Node:
        name = check_call(node, self.quantities)
        args = [self.visit(a, depth + 1) for a in node.args]
        if name in ("held", "recently"):
            return self.temporal_call(name, args, node)
        for a in args:
            expect_number(a, name + "()")
        if name == "abs":
            a = args[0]
            g = a.fn

            def absolute(s: Snapshot) -> Value:
                v = g(s)
                return None if v is None else abs(float(v))
            if a.is_const:
                out = const_node(a.type, abs(float(a.const or 0.0)), node.col_offset)
                out.bare = a.bare
                return out
            code = self.tmp(f"None if {a.code} is None else abs({a.code})")
            return Node(a.type, absolute, node.col_offset, code=code)
        first = args[0]
        for other in args[1:]:
            check_dims(first, other, name + "()")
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
            return const_node(dim_type, pick(float(a.const or 0.0) for a in args), node.col_offset)
        codes = [a.code for a in args]
        code = self.tmp(f"None if ({self.unknown(args)}) else {name}({', '.join(codes)})")
        return Node(dim_type, extreme, node.col_offset, code=code)

    def temporal_call(self, name: str, args: list[Node], node: ast.Call) -> Node:
        cond, duration = args
        hold_s = check_temporal(name, cond, duration)
        k = len(self.updaters)
        value = temporal_value(self.cell, k)
        text = " ".join(self.src[node.col_offset:node.end_col_offset or 0].split())

        if name == "held":
            self.updaters.append(held_update(k, cond.fn, hold_s))
            # The same update as statements of the generated evaluator (see GuardCode).
            self.lines += [f"{INLINE}_h = S[{k}]", f"{INLINE}_c = {truth_test(cond)}",
                           f"{INLINE}_h.since = (now if _h.since is None else _h.since) "
                           "if _c else None",
                           f"{INLINE}_h.value = (now - _h.since >= {hold_s!r}) if _c else "
                           f"(False if {falsity_test(cond)} else None)"]
            # held(c, d) is true only while c is, and only once c has lasted d, which takes
            # the phase at least d: the analysis sees c, a warm-up of its own, and that.
            warm = Logic("atom", atom=Atom(f"warm-up of {text}"))
            lasted = Logic("atom", atom=Atom(f"phase.elapsed >= {hold_s!r}", "phase.elapsed",
                                             ">=", hold_s, text, self.lead + node.col_offset,
                                             name))
            logic = _and([cond.logic or Logic("const", value=bool(cond.const)), warm, lasted])
            return Node(BOOL, value, node.col_offset, logic=logic, code=self.tmp(f"S[{k}].value"))

        self.updaters.append(recently_update(k, cond.fn, hold_s))
        self.closure_updaters = True
        return Node(BOOL, value, node.col_offset, logic=Logic("atom", atom=Atom(text)),
                    code=self.tmp(f"S[{k}].value"))
