"""The source generator of a phase's decision: its guards as one straight-line function.

:func:`compile_decision` joins the statements the compiler wrote for each guard (its
:class:`~alligatr.mission.guards.runtime.GuardCode`) into one Python function that reads each
signal, and checks its staleness, once for all the guards of a phase; the engine runs it on
every planner tick. It reads the guards' private parts (their code, closures and cache): it is
the guard's other half, kept apart because it is a compiler of its own.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

from alligatr.mission.guards.runtime import (
    INLINE,
    Guard,
    PhaseDecider,
    as_number,
    divide,
    stamp_is_fresh,
)

_GENERATED_GLOBALS: dict[str, object] = {
    "__builtins__": {}, "_fresh": stamp_is_fresh, "_num": as_number, "_div": divide,
    "abs": abs, "min": min, "max": max, "type": type, "float": float}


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
            if line.startswith(INLINE):
                if code.inlined:
                    out.append(subst(line[len(INLINE):]))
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
    # Only text built here, from the guards' GuardCode.
    exec(compile(source, "<alligatr guards>", "exec"), namespace)
    decide = namespace["decide"]
    decide.__doc__ = source
    return decide  # type: ignore[return-value]


_ASSIGNED = re.compile(r"^(R\d+|G\d+_\d+|_[shc]) = ")
_LOCAL = re.compile(r"\b(?:R\d+|G\d+_\d+|_[shc])\b")


def _without_dead_lines(body: list[str], reads: Mapping[str, tuple[str, bool, float | None]]
                        ) -> list[str]:
    """``body`` less the assignments nothing after them uses.

    The tests of the guards (see :func:`~alligatr.mission.guards.nodes.truth_test`) read
    signals and comparisons directly, so most three-valued temporaries are never used, and the
    reads of a signal only ``held()`` needed once its closure is inlined may go too. Then a
    boolean read's normalization (to True, False or None) goes when every use is ``is True``
    or ``is False``, which mean the same of the raw value.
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
