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
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from alligatr.errors import Diagnostic, Related
from alligatr.mission.guards import Atom, Guard, Logic
from alligatr.mission.model import Mission, Phase, PluginRef
from alligatr.mission.signals import Entry, SignalTable

# Enumeration grows as 3^atoms: guards whose atoms combine in more ways than this are not
# analysed (no warning rather than a slow validate).
MAX_COMBINATIONS = 4096

T, F, U = True, False, None


def check_mission(mission: Mission, *, structural_errors: bool = False,
                  follows_focus: Callable[[PluginRef], bool] | None = None) -> list[Diagnostic]:
    """Every semantic problem of ``mission``.

    Args:
        mission: The mission as built by the loader (possibly with some parts left out).
        follows_focus: Says whether a motion plugin flies relative to the focus target (the
            registry knows); phases flying one need a focus (W203).
        structural_errors: The loader already reported errors that change the graph; the
            reachability checks are then skipped, as their findings would be noise.
    """
    out: list[Diagnostic] = []
    if not structural_errors:
        out += _graph_checks(mission)
    table = SignalTable(mission.targets, {})
    for phase in mission.phases.values():
        out += _guard_checks(mission, phase, table)
    out += _rule_checks(mission, table, structural_errors=structural_errors)
    out += _focus_checks(mission, follows_focus)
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


def _guard_checks(mission: Mission, phase: Phase, table: SignalTable) -> list[Diagnostic]:
    """Dead, never-true and overlapping transitions of one phase."""
    out: list[Diagnostic] = []
    ordered = mission.transitions_from(phase.name)  # safety rules first, as the engine checks
    dead: set[int] = set()
    for j, t in enumerate(ordered):
        if t.safety:
            continue  # rules are checked once, for the mission (_rule_checks)
        alone = _Analysis(table, t.guard.logic)
        if alone.decided and alone.never_true():
            out.append(Diagnostic("W303", "warning", f"the guard of the transition to {t.dest!r} "
                                  "is never true", t.guard_span,
                                  "check the comparisons; this transition can never fire"))
            dead.add(j)
            continue
        earlier = ordered[:j]
        if not earlier:
            continue
        analysis = _Analysis(table, t.guard.logic, *(e.guard.logic for e in earlier))
        if analysis.decided and not analysis.first_alone():
            # Name the earlier guards that shadow it on their own; failing that, every earlier
            # guard that can be true together with it.
            blamed = [e for e in earlier
                      if not _Analysis(table, t.guard.logic, e.guard.logic).first_alone()]
            blamed = blamed or [e for e in earlier
                                if _Analysis(table, t.guard.logic, e.guard.logic).both_true()]
            names = ", ".join(repr(e.name) if e.safety else f"to {e.dest!r}" for e in blamed)
            out.append(Diagnostic(
                "W301", "warning", f"transition to {t.dest!r} can never fire: whenever its guard "
                f"is true, an earlier one is too ({names})", t.guard_span,
                "reorder the transitions, or tighten the earlier guard",
                tuple(Related(e.guard_span, "this earlier guard is true then") for e in blamed)))
            dead.add(j)
    own = [(j, t) for j, t in enumerate(ordered) if not t.safety]
    for a, (i, first) in enumerate(own):
        for j, second in own[a + 1:]:
            if first.dest == second.dest or i in dead or j in dead:
                continue
            if _Analysis(table, first.guard.logic, second.guard.logic).both_true():
                out.append(Diagnostic(
                    "W302", "warning", f"the guards of the transitions to {first.dest!r} and "
                    f"{second.dest!r} can both be true; the first listed wins",
                    second.guard_span,
                    f"if that is what you mean, say so with 'and not ({first.when})' on this "
                    "guard (it then also waits while that guard is unknown); otherwise "
                    "reorder the transitions",
                    (Related(first.guard_span, f"the transition to {first.dest!r} comes "
                             "first"),)))
    return out


def _rule_checks(mission: Mission, table: SignalTable, *,
                 structural_errors: bool) -> list[Diagnostic]:
    """Safety rules that never fire, fire always, or leave the phase they lead to."""
    out: list[Diagnostic] = []
    for rule in mission.safety:
        sample = next((t for ts in mission.safety_transitions.values() for t in ts
                       if t.name == rule.name), None)
        if sample is None:
            continue
        analysis = _Analysis(table, sample.guard.logic)
        if not analysis.decided:
            continue
        if analysis.never_true():
            out.append(Diagnostic("W303", "warning", f"safety rule {rule.name!r} is never true",
                                  rule.guard_span, "check the comparisons; the rule can never "
                                  "fire"))
        elif analysis.always_true():
            out.append(Diagnostic(
                "W304", "warning", f"safety rule {rule.name!r} is always true: every phase it "
                f"covers would leave for {rule.dest!r} at once", rule.guard_span,
                "check the guard; a safety rule says when something has gone wrong"))
        # A misspelt except: would make this a consequence of an error already reported.
        if rule.dest in rule.applies_to and not structural_errors:
            out.append(Diagnostic(
                "W305", "warning", f"safety rule {rule.name!r} leaves {rule.dest!r}, the phase "
                "it leads to, so it would enter that phase again on every tick it holds",
                rule.span, f"add {rule.dest} to the rule's except:"))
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
        combinations = 1
        for group in self.groups:
            combinations *= len(group.choices)
            if combinations > MAX_COMBINATIONS:
                break
        self.decided = combinations <= MAX_COMBINATIONS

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
        if not self.decided:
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
        """The first guard is true under no assignment (False if undecided)."""
        return self.decided and not any(_eval(self.guards[0], v) is True
                                        for v in self.assignments())

    def always_true(self) -> bool:
        """The first guard is true whenever every signal is known (False if undecided)."""
        return self.decided and all(_eval(self.guards[0], v) is True
                                    for v in self.assignments(allow_unknown=False))

    def both_true(self) -> bool:
        """Some assignment makes every guard true (False if undecided)."""
        return self.decided and any(all(_eval(g, v) is True for g in self.guards)
                                    for v in self.assignments())

    def first_alone(self) -> bool:
        """Some assignment makes the first guard true and none of the others.

        True if undecided: only a proof of the contrary makes a transition dead.
        """
        if not self.decided:
            return True
        first, rest = self.guards[0], self.guards[1:]
        return any(_eval(first, v) is True and not any(_eval(g, v) is True for g in rest)
                   for v in self.assignments())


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


def _focus_checks(mission: Mission,
                  follows_focus: Callable[[PluginRef], bool] | None) -> list[Diagnostic]:
    """Warn where a phase relies on the focus but may be entered with none set."""
    lacking = phases_without_focus(mission)
    out: list[Diagnostic] = []
    for name, phase in mission.phases.items():
        if name not in lacking or phase.final:
            continue
        reasons = []
        if follows_focus is not None and follows_focus(phase.motion):
            reasons.append(f"flies {phase.motion.name}, which follows the focus")
        if phase.collect is not None and phase.collect.target == "focus":
            reasons.append("collects for the focus")
        if any(_reads_focus(t.guard) for t in phase.transitions):
            reasons.append("reads focus.* in its guards")
        if reasons:
            out.append(Diagnostic(
                "W203", "warning", f"phase {name!r} {' and '.join(reasons)}, but it can be "
                "entered before a focus is set", phase.span,
                "give the transitions into it a focus: (a target or next_target)"))
    return out
