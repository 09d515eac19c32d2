"""A part of a guard as the compiler builds it, and its tests in the generated evaluator.

A :class:`Node` holds the three forms of one sub-expression side by side: the closure that
evaluates it on a :class:`~alligatr.mission.guards.runtime.Snapshot`, its value as a local or
a literal of the generated evaluator (:mod:`alligatr.mission.guards.codegen`), and its
abstract form (:class:`~alligatr.mission.guards.logic.Logic`), with its type and place for the
language's rules.
"""

from __future__ import annotations

from dataclasses import dataclass

from alligatr.mission.guards.language import Value
from alligatr.mission.guards.logic import Logic
from alligatr.mission.guards.runtime import Evaluator, Snapshot
from alligatr.mission.signals import BoolType, GType


@dataclass
class Node:
    """A part of a guard as compiled: its type, its closure, its code and its abstract form."""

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
    # and that it is False; empty: derived from ``code`` (see truth_test and falsity_test).
    truth: str = ""
    falsity: str = ""


def const_node(gtype: GType, value: Value, offset: int, logic: Logic | None = None) -> Node:
    """A node of constant ``value``: a literal, a mission constant or a folded expression."""
    def fn(s: Snapshot, _v: Value = value) -> Value:
        return _v
    if logic is None and isinstance(gtype, BoolType):
        logic = Logic("const", value=bool(value))
    code = repr(value) if isinstance(value, bool) or value is None else repr(float(value))
    return Node(gtype, fn, offset, const=value, is_const=True, logic=logic, code=code)


def truth_test(n: Node) -> str:
    """A test that ``n`` is True, for the generated evaluator: no three-valued temporary."""
    if n.is_const:
        return "True" if n.const is True else "False"
    return n.truth or f"({n.code} is True)"


def falsity_test(n: Node) -> str:
    """A test that ``n`` is False (not unknown)."""
    if n.is_const:
        return "True" if n.const is False else "False"
    return n.falsity or f"({n.code} is False)"


def fold_kleene(consts: list[Node], *, all_true: bool) -> bool:
    """The ``and`` (``all_true``) or the ``or`` of constant conditions."""
    values = [bool(c.const) for c in consts]
    return all(values) if all_true else any(values)
