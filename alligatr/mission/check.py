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
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from alligatr.errors import Diagnostic, Related, Span
from alligatr.mission.guards import Atom, Guard, Logic
from alligatr.mission.model import Mission, Phase, PluginRef
from alligatr.mission.signals import MISSION_TIME, Entry, NumType, SignalTable
from alligatr.units import format_quantity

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
    # The time limit bounds the times a guard reads (Signal.up_to).
    table = SignalTable(mission.targets, {MISSION_TIME: mission.mission_time_s})
    if not structural_errors:
        out += _graph_checks(mission, _never_true(mission, table))
    ranged, explained = _range_checks(mission, table)
    out += ranged
    for phase in mission.phases.values():
        out += _guard_checks(mission, phase, table, explained)
    out += _rule_checks(mission, table, explained, structural_errors=structural_errors)
    out += _focus_checks(mission, follows_focus)
    return out


# ---------------------------------------------------------------------------------------------
# The graph


def _never_true(mission: Mission, table: SignalTable) -> set[int]:
    """The guards (by id) of the transitions and rules that can never fire: no edge."""
    verdicts: dict[int, bool] = {}
    for name in mission.phases:
        for t in mission.transitions_from(name):
            key = id(t.guard)
            if key not in verdicts:
                verdicts[key] = _Analysis(table, t.guard.logic).never_true()
    return {key for key, never in verdicts.items() if never}


def _edges(mission: Mission, never: set[int], *, with_time_limit: bool
           ) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {p: set() for p in mission.phases}
    for name in mission.phases:
        for t in mission.transitions_from(name):
            if (t.name == "time_limit" and not with_time_limit) or id(t.guard) in never:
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


def _graph_checks(mission: Mission, never: set[int]) -> list[Diagnostic]:
    """Unreachable phases and traps; a transition that can never fire is no way out."""
    out: list[Diagnostic] = []
    if mission.initial not in mission.phases:
        return out
    # Reachability counts every transition, so that a dead one is told once (W303, W306 and
    # the trap below), not again for each phase behind it.
    edges = _edges(mission, set(), with_time_limit=True)
    reached = _reachable(mission.initial, edges)
    for name, phase in mission.phases.items():
        if name not in reached:
            out.append(Diagnostic("W201", "warning", f"phase {name!r} is unreachable from "
                                  f"{mission.initial!r}", phase.span,
                                  "add a transition to it, or remove it"))
    no_limit = _edges(mission, never, with_time_limit=False)
    for name, phase in mission.phases.items():
        if phase.final or name not in reached:
            continue
        if not _reachable(name, no_limit) & mission.finals:
            dead = [t.dest for t in phase.transitions if id(t.guard) in never]
            why = (f"; its transition{'s' if len(dead) > 1 else ''} to "
                   + ", ".join(repr(d) for d in dead) + " can never fire") if dead else ""
            out.append(Diagnostic(
                "E207", "error", f"no final phase can be reached from {name!r} except by the "
                f"time limit{why}", phase.span,
                "add a transition that leads on towards " + ", ".join(sorted(mission.finals))))
        elif not phase.transitions:
            out.append(Diagnostic(
                "W202", "warning", f"phase {name!r} has no transitions of its own; only "
                + ", ".join(sorted({t.name for t in mission.transitions_from(name)}))
                + " can leave it", phase.span, "add transitions: that say when it is done"))
    return out


# ---------------------------------------------------------------------------------------------
# The guards


def _guard_checks(mission: Mission, phase: Phase, table: SignalTable, explained: set[int]
                  ) -> list[Diagnostic]:
    """Dead, never-true and overlapping transitions of one phase.

    A guard in ``explained`` has had a comparison reported as decided by its signal's range
    (W306): its being never true is that comparison's doing, and is not said again.
    """
    out: list[Diagnostic] = []
    ordered = mission.transitions_from(phase.name)  # safety rules first, as the engine checks
    dead: set[int] = set()
    for j, t in enumerate(ordered):
        if t.safety:
            continue  # rules are checked once, for the mission (_rule_checks)
        alone = _Analysis(table, t.guard.logic)
        if alone.decided and alone.never_true():
            if id(t.guard) not in explained:
                out.append(Diagnostic("W303", "warning", "the guard of the transition to "
                                      f"{t.dest!r} is never true", t.guard_span,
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


def _rule_checks(mission: Mission, table: SignalTable, explained: set[int], *,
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
            if id(sample.guard) not in explained:
                out.append(Diagnostic("W303", "warning", f"safety rule {rule.name!r} is never "
                                      "true", rule.guard_span, "check the comparisons; the rule "
                                      "can never fire"))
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


def _range_checks(mission: Mission, table: SignalTable) -> tuple[list[Diagnostic], set[int]]:
    """Comparisons that their signal's range decides, and the guards (by id) holding them.

    ``drone.battery < 20`` is true whenever the battery is known (it is a fraction from 0 to
    1: 20 % is 0.2), ``drone.heading > 400 deg`` never is, nor is ``held(c, 1e9 s)`` in a
    mission with an 8 min time limit.
    """
    guards: list[tuple[Guard, Span]] = [(t.guard, t.guard_span)
                                        for p in mission.phases.values() for t in p.transitions]
    for rule in mission.safety:
        sample = next((t for ts in mission.safety_transitions.values() for t in ts
                       if t.name == rule.name), None)
        if sample is not None and rule.name != "time_limit":
            guards.append((sample.guard, rule.guard_span))
    out: list[Diagnostic] = []
    explained: set[int] = set()
    for guard, span in guards:
        seen: set[str] = set()
        for atom in _atoms(guard.logic):
            if atom.key in seen or atom.signal is None:
                continue
            seen.add(atom.key)
            verdict = _decided(atom, table.range(atom.signal))
            if verdict is None:
                continue
            explained.add(id(guard))
            out.append(_range_diagnostic(atom, verdict, table, span))
    return out, explained


def _decided(atom: Atom, bounds: tuple[float | None, float | None]) -> bool | None:
    """The truth of ``atom`` wherever its signal's value is in ``bounds``; None if it varies."""
    low, high = bounds
    if atom.op is None or atom.bound is None or (low is None and high is None):
        return None
    b = atom.bound
    eps = 1e-6 * max(1.0, abs(b))
    points = [v for v in (low, high, b, b - eps, b + eps, b - 1.0, b + 1.0) if v is not None]
    inside = [v for v in points if (low is None or v >= low) and (high is None or v <= high)]
    truths = {_truth(atom, v) for v in inside}
    return truths.pop() if len(truths) == 1 else None


def _range_diagnostic(atom: Atom, verdict: bool, table: SignalTable, span: Span) -> Diagnostic:
    entry = table.get(atom.signal or "")
    assert entry is not None
    assert entry.signal is not None
    assert atom.bound is not None
    signal = entry.signal
    _, high = table.range(entry.name)
    assert isinstance(signal.type, NumType)
    if atom.implied_by:  # held(c, d): d longer than the mission can last
        assert high is not None
        dim = signal.type.dim
        return Diagnostic(
            "W306", "warning", f"{atom.text} is never true: it needs "
            f"{format_quantity(atom.bound, dim)} of the phase, and the time limit ends the "
            f"mission after {format_quantity(high, dim)}", span,
            f"shorten the duration, or lengthen {MISSION_TIME}")
    reach = signal.range_text + (f", {format_quantity(high, signal.type.dim)}"
                                 if signal.up_to == MISSION_TIME and high is not None else "")
    hint = "check the number and its unit"
    if signal.range == (0.0, 1.0) and atom.bound > 1.0:
        hint = (f"{entry.name} is a fraction: {atom.bound:g} % is {atom.bound / 100:g}, as in "
                f"{atom.text.replace(_number_text(atom.text), f'{atom.bound / 100:g}', 1)}")
    return Diagnostic(
        "W306", "warning", f"{atom.text} is {'always' if verdict else 'never'} true: "
        f"{entry.name} is {reach}", span, hint)


def _number_text(text: str) -> str:
    """The last number written in a comparison's text (``20`` in ``drone.battery < 20``)."""
    found = re.findall(r"[0-9]+(?:\.[0-9]*)?(?:[eE][+-]?[0-9]+)?", text)
    return found[-1] if found else text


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
        """Each group's truth assignments; a numeric signal's only within its range."""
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
            low, high = self.table.range(atoms[0].signal or "")
            candidates += [v for v in (low, high) if v is not None]
            choices = {tuple(_truth(a, v) for a in atoms) for v in candidates
                       if math.isfinite(v) and (low is None or v >= low)
                       and (high is None or v <= high)}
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
