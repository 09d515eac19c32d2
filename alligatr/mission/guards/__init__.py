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

- :mod:`alligatr.mission.guards.language`: the limits, the functions and comparisons, the
  quantities' placeholders and the checks of the raw text, and the type and unit rules.
- :mod:`alligatr.mission.guards.compiler`: :func:`compile_guard`, each node of the parsed
  guard to its closure, its generated code and its abstract form.
- :mod:`alligatr.mission.guards.nodes`: a node as the compiler builds it, and its tests in the
  generated code.
- :mod:`alligatr.mission.guards.logic`: the abstract form, a :class:`Logic` formula over
  :class:`Atom` conditions, that the validator's analysis reads.
- :mod:`alligatr.mission.guards.runtime`: :class:`Snapshot`, the compiled :class:`Guard`, its
  :class:`GuardState` and the updates of ``held`` and ``recently``.
- :mod:`alligatr.mission.guards.codegen`: :func:`compile_decision`, a phase's guards as one
  generated function (a :data:`PhaseDecider`).

:class:`~alligatr.errors.GuardError`, what a guard that does not compile raises, is defined
with the other errors in :mod:`alligatr.errors` and re-exported here.
"""

from __future__ import annotations

from alligatr.errors import GuardError
from alligatr.mission.guards.codegen import compile_decision
from alligatr.mission.guards.compiler import compile_guard
from alligatr.mission.guards.language import (
    COMPARISONS,
    FUNCTIONS,
    MAX_AST_NODES,
    MAX_GUARD_CHARS,
    MAX_NESTING,
    MAX_NUMBER_CHARS,
    Function,
    Value,
)
from alligatr.mission.guards.logic import Atom, Logic
from alligatr.mission.guards.runtime import Guard, GuardState, PhaseDecider, Snapshot

__all__ = [
    "COMPARISONS",
    "FUNCTIONS",
    "MAX_AST_NODES",
    "MAX_GUARD_CHARS",
    "MAX_NESTING",
    "MAX_NUMBER_CHARS",
    "Atom",
    "Function",
    "Guard",
    "GuardError",
    "GuardState",
    "Logic",
    "PhaseDecider",
    "Snapshot",
    "Value",
    "compile_decision",
    "compile_guard",
]
