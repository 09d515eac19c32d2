"""Semantic checks of a loaded mission: its graph and its guards.

The graph checks find phases that cannot be reached, phases from which the mission can never
finish, and final phases that would not end it. The guard analysis finds transitions that can
never fire (shadowed by an always-true guard before them, or never true themselves) and pairs
of transitions whose guards can both be true while leading to different phases, where only the
declared order decides.

The analysis is exact over the guards' abstract form (:class:`~alligatr.mission.guards.Logic`):
it enumerates every assignment of true, false or unknown to the atoms two guards read, keeping
only those the signal catalogue allows (a moving target is not lost; an unknown signal makes
all its comparisons unknown; comparisons of one signal with constants must agree with some
value), and evaluates both guards with Kleene's logic. Guards too large to enumerate are left
alone rather than guessed at.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass

from alligatr.errors import Diagnostic, Related
from alligatr.mission.guards import Atom, Guard, Logic
from alligatr.mission.model import Mission, Phase, Transition
from alligatr.mission.signals import Entry, SignalTable
from alligatr.mission.yamlsrc import SourceMap

# Enumeration grows as 3^atoms; beyond this many choice groups the pair is not analysed.
MAX_GROUPS = 10

T, F, U = True, False, None


def check_mission(mission: Mission, source: SourceMap, *,
                  structural_errors: bool = False) -> list[Diagnostic]:
    """Every semantic problem of ``mission``.

    Args:
        mission: The mission as built by the loader (possibly with some parts left out).
        source: The document's source map, for positions.
        structural_errors: The loader already reported errors that change the graph; the
            reachability checks are then skipped, as their findings would be noise.
    """
    out: list[Diagnostic] = []
    if not structural_errors:
        out += _graph_checks(mission)
    table = SignalTable(mission.targets, {})
    for phase in mission.phases.values():
        out += _guard_checks(phase, table)
    out += _focus_checks(mission)
    return out


# ---------------------------------------------------------------------------------------------
# The graph


def _edges(mission: Mission, *, with_time_limit: bool) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {p: set() for p in mission.phases}
    for name in mission.phases:
        for t in mission.transitions_from(name):
            if t.name == "time_limit" and not with_time_limit:
                continue
            edges[name].add(t.dest)
    return edges


def _reachable(start: str, edges: dict[str, set[str]]) -> set[str]:
    seen = {start}
    stack = [start]
    while stack:
        for nxt in edges.get(stack.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return seen


def _graph_checks(mission: Mission) -> list[Diagnostic]:
    out: list[Diagnostic] = []
    if mission.initial not in mission.phases:
        return out
    edges = _edges(mission, with_time_limit=True)
    reached = _reachable(mission.initial, edges)
    for name, phase in mission.phases.items():
        if name not in reached:
            out.append(Diagnostic("W201", "warning", f"phase {name!r} is unreachable from "
                                  f"{mission.initial!r}", phase.span,
                                  "add a transition to it, or remove it"))
    no_limit = _edges(mission, with_time_limit=False)
    for name, phase in mission.phases.items():
        if phase.final or name not in reached:
            continue
        if not _reachable(name, no_limit) & mission.finals:
            out.append(Diagnostic(
                "E207", "error", f"no final phase can be reached from {name!r} except by the "
                "time limit", phase.span,
                "add a transition that leads on towards " + ", ".join(sorted(mission.finals))))
        elif not phase.transitions:
            out.append(Diagnostic(
                "W202", "warning", f"phase {name!r} has no transitions of its own; only "
                + ", ".join(sorted({t.name for t in mission.transitions_from(name)}))
                + " can leave it", phase.span, "add transitions: that say when it is done"))
    return out


# ---------------------------------------------------------------------------------------------
# The guards


def _guard_checks(phase: Phase, table: SignalTable) -> list[Diagnostic]:
    out: list[Diagnostic] = []
    ts = phase.transitions
    always: Transition | None = None
    for t in ts:
        if always is not None:
            out.append(Diagnostic(
                "W301", "warning", f"transition to {t.dest!r} can never fire: the guard of the "
                f"transition to {always.dest!r} before it is always true", t.guard_span,
                "reorder the transitions or tighten the earlier guard",
                (Related(always.guard_span, "this guard is always true"),)))
            continue
        analysis = _Analysis(table, t.guard.logic)
        if analysis.never_true():
            out.append(Diagnostic("W303", "warning", f"the guard of the transition to {t.dest!r} "
                                  "is never true", t.guard_span,
                                  "check the comparisons; this transition can never fire"))
        elif analysis.always_true():
            always = t
    for i, first in enumerate(ts):
        for second in ts[i + 1:]:
            if first.dest == second.dest or (always is not None and ts.index(always) < ts.index(
                    second)):
                continue
            if _Analysis(table, first.guard.logic, second.guard.logic).both_true():
                out.append(Diagnostic(
                    "W302", "warning", f"the guards of the transitions to {first.dest!r} and "
                    f"{second.dest!r} can both be true; the first listed wins",
                    second.guard_span,
                    f"to make the order explicit, add 'and not ({first.when})' to this guard; "
                    "or reorder the transitions",
                    (Related(first.guard_span, f"the transition to {first.dest!r} comes "
                             "first"),)))
    return out


def _atoms(logic: Logic) -> Iterator[Atom]:
    if logic.kind == "atom" and logic.atom is not None:
        yield logic.atom
    for a in logic.args:
        yield from _atoms(a)


def _eval(logic: Logic, values: dict[str, bool | None]) -> bool | None:
    kind = logic.kind
    if kind == "const":
        return logic.value
    if kind == "atom":
        assert logic.atom is not None
        return values[logic.atom.key]
    if kind == "not":
        v = _eval(logic.args[0], values)
        return None if v is None else not v
    results = [_eval(a, values) for a in logic.args]
    if kind == "and":
        if any(r is False for r in results):
            return False
        return None if any(r is None for r in results) else True
    if any(r is True for r in results):
        return True
    return None if any(r is None for r in results) else False


_OPS = {"<": lambda v, b: v < b, "<=": lambda v, b: v <= b, ">": lambda v, b: v > b,
        ">=": lambda v, b: v >= b, "==": lambda v, b: v == b, "!=": lambda v, b: v != b}


def _truth(atom: Atom, value: float) -> bool:
    assert atom.op is not None
    assert atom.bound is not None
    return bool(_OPS[atom.op](value, atom.bound))


@dataclass
class _Group:
    """Atoms that are decided together, with their consistent truth assignments.

    A group is one boolean signal, the comparisons of one numeric signal, or one opaque atom.
    """

    keys: tuple[str, ...]
    choices: list[tuple[bool | None, ...]]


class _Analysis:
    def __init__(self, table: SignalTable, *guards: Logic) -> None:
        self.table = table
        self.guards = guards
        atoms: dict[str, Atom] = {}
        for g in guards:
            for a in _atoms(g):
                atoms.setdefault(a.key, a)
        self.atoms = atoms
        self.groups = self._groups()

    def _groups(self) -> list[_Group]:
        numeric: dict[str, list[Atom]] = {}
        groups: list[_Group] = []
        for a in self.atoms.values():
            if a.signal is not None and a.op is not None and a.bound is not None:
                numeric.setdefault(a.signal, []).append(a)
            else:
                groups.append(_Group((a.key,), [(T,), (F,), (U,)]))
        for atoms in numeric.values():
            bounds = sorted({a.bound for a in atoms if a.bound is not None})
            candidates: list[float] = []
            for b in bounds:
                eps = 1e-6 * max(1.0, abs(b))
                candidates += [b - eps, b, b + eps]
            candidates += [bounds[0] - 1.0, bounds[-1] + 1.0]
            choices = {tuple(_truth(a, v) for a in atoms) for v in candidates
                       if math.isfinite(v)}
            unknown: tuple[bool | None, ...] = tuple(U for _ in atoms)
            groups.append(_Group(tuple(a.key for a in atoms), [*sorted(choices), unknown]))
        return groups

    def assignments(self, *, allow_unknown: bool = True) -> Iterator[dict[str, bool | None]]:
        if len(self.groups) > MAX_GROUPS:
            return
        for combo in itertools.product(*(g.choices for g in self.groups)):
            values: dict[str, bool | None] = {}
            for group, choice in zip(self.groups, combo, strict=True):
                values.update(zip(group.keys, choice, strict=True))
            if not allow_unknown and any(v is None for v in values.values()):
                continue
            if self._consistent(values):
                yield values

    def _entry(self, key: str) -> Entry | None:
        atom = self.atoms[key]
        return self.table.get(atom.signal) if atom.signal else None

    def _consistent(self, values: dict[str, bool | None]) -> bool:
        known_owners: set[str] = set()
        for key, value in values.items():
            entry = self._entry(key)
            if entry is None or entry.signal is None:
                continue
            owner = entry.target
            if value is not None and owner is not None:
                known_owners.add(owner)
            if (value is not None and entry.signal.while_tracked and owner is not None
                    and values.get(f"{owner}.lost", F) is True):
                return False
            if value is True and self.atoms[key].op is None:
                prefix = key.rsplit(".", 1)[0] + "."
                for sibling, want in entry.signal.implies.items():
                    got = values.get(prefix + sibling, want)
                    if got is not None and got != want:
                        return False
        all_localized = values.get("all_localized")
        if "next_target" in known_owners and all_localized is True:
            return False  # a next target exists only while some target is unlocalized
        if values.get("next_target.localized") is True:
            return False
        if all_localized is True:
            for target in self.table.targets:
                for flag in ("localized", "coarse_done", "fine_done"):
                    if values.get(f"{target}.{flag}", T) is False:
                        return False
        return True

    def never_true(self) -> bool:
        if len(self.groups) > MAX_GROUPS:
            return False
        return not any(_eval(self.guards[0], v) is True for v in self.assignments())

    def always_true(self) -> bool:
        if len(self.groups) > MAX_GROUPS:
            return False
        return all(_eval(self.guards[0], v) is True
                   for v in self.assignments(allow_unknown=False))

    def both_true(self) -> bool:
        if len(self.groups) > MAX_GROUPS:
            return False
        return any(all(_eval(g, v) is True for g in self.guards) for v in self.assignments())


# ---------------------------------------------------------------------------------------------
# The focus


def _reads_focus(guard: Guard) -> bool:
    return any(name.startswith("focus.") for name in guard.reads)


def phases_without_focus(mission: Mission) -> set[str]:
    """The phases that can be entered (or, the initial one, begun) before a focus is set."""
    if mission.initial not in mission.phases:
        return set()
    # may_lack[p]: p can be entered (or, for the initial phase, begun) with no focus.
    # A transition's focus: sets it for good, so only transitions without one carry the lack.
    may_lack = {p: False for p in mission.phases}
    may_lack[mission.initial] = True
    changed = True
    while changed:
        changed = False
        for name in mission.phases:
            if not may_lack[name]:
                continue
            for t in mission.transitions_from(name):
                if t.focus is None and t.dest in may_lack and not may_lack[t.dest]:
                    may_lack[t.dest] = True
                    changed = True
    return {p for p, lacking in may_lack.items() if lacking}


def focus_warning(phase: str, reasons: list[str], mission: Mission) -> Diagnostic:
    """W203 for ``phase``, which relies on the focus for ``reasons``."""
    return Diagnostic(
        "W203", "warning", f"phase {phase!r} {' and '.join(reasons)}, but it can be entered "
        "before a focus is set", mission.phases[phase].span,
        "give the transitions into it a focus: (a target or next_target)")


def _focus_checks(mission: Mission) -> list[Diagnostic]:
    """Warn where a phase relies on the focus but may be entered with none set."""
    lacking = phases_without_focus(mission)
    out: list[Diagnostic] = []
    for name, phase in mission.phases.items():
        if name not in lacking or phase.final:
            continue
        reasons = []
        if phase.collect is not None and phase.collect.target == "focus":
            reasons.append("collects for the focus")
        if any(_reads_focus(t.guard) for t in phase.transitions):
            reasons.append("reads focus.* in its guards")
        if reasons:
            out.append(focus_warning(name, reasons, mission))
    return out
