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
alone rather than guessed at. Guards that read unrelated signals are not enumerated together
at all (what one allows says nothing of the other), and the whole analysis of a mission has a
budget of steps, so that the largest missions the file limits allow are checked in seconds:
where it stops, or where a phase has too many overlapping pairs to list, a W307 says what was
left unchecked.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from alligatr.errors import Diagnostic, Related, Span
from alligatr.mission.guards import COMPARISONS, Atom, Guard, Logic
from alligatr.mission.model import Mission, Phase, PluginRef, Transition
from alligatr.mission.signals import MISSION_TIME, TARGET_ALIASES, Entry, NumType, SignalTable
from alligatr.units import format_quantity

# Enumeration grows as 3^atoms: guards whose atoms combine in more ways than this are not
# analysed (no warning rather than a slow validate).
MAX_COMBINATIONS = 4096
# The steps the guard analysis may take (see _GuardAnalysis), in one phase and in the whole
# mission: about a third of a second and about a second. The reference mission takes about
# 2,500; where a mission needs more, a W307 says where the analysis stopped.
PHASE_STEPS = 300_000
ANALYSIS_STEPS = 1_000_000
# Overlapping pairs (W302) reported per phase: past these the search stops, with a W307.
MAX_OVERLAPS = 10
# Earlier guards a W301 names as those that shadow the transition, at the most.
MAX_BLAMED = 5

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
    analysis = _GuardAnalysis(mission, table)
    ranged, analysis.explained = _range_checks(mission, table)
    out += ranged
    out += analysis.rules()
    out += analysis.phases()
    out += analysis.stopped()
    if not structural_errors:
        out += _graph_checks(mission, analysis.never_true())
    out += _rule_checks(mission, structural_errors=structural_errors)
    out += _focus_checks(mission, follows_focus)
    return out


# ---------------------------------------------------------------------------------------------
# The graph


def _edges(mission: Mission, never: set[int], *, with_time_limit: bool
           ) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {p: set() for p in mission.phases}
    for name in mission.phases:
        for t in mission.transitions_from(name):
            if (t.name == "time_limit" and not with_time_limit) or id(t.guard.logic) in never:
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
    # The phases from which a final phase can be reached without the time limit: the finals
    # and, going back along the transitions, every phase that leads to one.
    into: dict[str, set[str]] = {}
    for name, dests in _edges(mission, never, with_time_limit=False).items():
        for dest in dests:
            into.setdefault(dest, set()).add(name)
    finishing: set[str] = set()
    for final in mission.finals:
        finishing |= _reachable(final, into)
    for name, phase in mission.phases.items():
        if phase.final or name not in reached:
            continue
        if name not in finishing:
            dead = [t.dest for t in phase.transitions if id(t.guard.logic) in never]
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


@dataclass
class _Facts:
    """What the analysis knows of one guard on its own (see :meth:`_GuardAnalysis.facts`).

    ``classes`` are the coupling classes of its atoms (:func:`_classes`): two guards with none
    in common constrain each other in no way. ``satisfiable`` is False when the guard is too
    large to enumerate (not ``decided``). ``certain`` says it is true with every signal
    unknown, and so, Kleene's logic being monotone, whatever the signals are.
    """

    logic: Logic
    atoms: dict[str, Atom]
    classes: frozenset[str]
    certain: bool
    decided: bool = False
    satisfiable: bool = False


class _OutOfSteps(Exception):
    """The guard analysis has used its steps: the phase's, or (``mission``) the mission's.

    ``place`` is that of the transition whose check ran out, from 1 (set by the phase's check).
    """

    def __init__(self, *, mission: bool) -> None:
        super().__init__()
        self.mission = mission
        self.place = 0


class _GuardAnalysis:
    """The guard checks of one mission (W301 to W304), within a budget of steps.

    A step is one atom gathered, set in an assignment or placed in a numeric group, one node
    of a guard evaluated, or one earlier transition looked at: work that takes about the same
    time, a microsecond or less. Each phase has :data:`PHASE_STEPS` and the mission
    :data:`ANALYSIS_STEPS`. Steps are counted as the work is done, so the analysis stops at a
    definite place, the check that ran out: everything found before it stands, and a W307
    says what was left.
    """

    def __init__(self, mission: Mission, table: SignalTable) -> None:
        self.mission = mission
        self.table = table
        self.left = ANALYSIS_STEPS
        self.phase_left = ANALYSIS_STEPS
        self.known: dict[int, _Facts] = {}  # by the id of the guard's logic (kept in its facts)
        # The guards (by the id of their logic) with a comparison that their signal's range
        # decides (W306, said by _range_checks): their being never true is not said again.
        self.explained: set[int] = set()
        self.stop: Diagnostic | None = None  # where the mission's steps ran out

    def spend(self, steps: int) -> None:
        """Take ``steps``, or raise :class:`_OutOfSteps` (and take all) if they are not left."""
        if steps > self.left or steps > self.phase_left:
            mission = steps > self.left
            self.left = 0 if mission else self.left
            self.phase_left = 0
            raise _OutOfSteps(mission=mission)
        self.left -= steps
        self.phase_left -= steps

    def analysis(self, *facts: _Facts, within: frozenset[str] | None = None) -> _Analysis:
        """The analysis of these guards, its work paid for as it is done."""
        return _Analysis(self.table, *(f.logic for f in facts), within=within, charge=self.spend)

    def facts(self, logic: Logic) -> _Facts:
        """The facts of one guard, found once per mission (a rule's guard stands in each phase)."""
        known = self.known.get(id(logic))
        if known is None:
            atoms: dict[str, Atom] = {}
            for a in _atoms(logic):
                atoms.setdefault(a.key, a)
            classes = frozenset(c for a in atoms.values() for c in _classes(a, self.table))
            known = _Facts(logic, atoms, classes, _eval(logic, {}) is True)
            analysis = self.analysis(known)
            known.decided = analysis.decided
            known.satisfiable = analysis.decided and not analysis.never_true()
            self.known[id(logic)] = known
        return known

    # -- the safety rules -----------------------------------------------------------------

    def rules(self) -> list[Diagnostic]:
        """Safety rules that are never true (W303) or always true (W304)."""
        samples: dict[str, Transition] = {}  # each rule's first expansion
        for ts in self.mission.safety_transitions.values():
            for t in ts:
                samples.setdefault(t.name, t)
        out: list[Diagnostic] = []
        for place, rule in enumerate(self.mission.safety, 1):
            sample = samples.get(rule.name)
            if sample is None:
                continue
            try:
                facts = self.facts(sample.guard.logic)
                always = facts.satisfiable and self.analysis(facts).always_true()
            except _OutOfSteps:
                self.stop = _stopped(
                    f"the guard analysis stopped at the mission's limit of {ANALYSIS_STEPS:,} "
                    f"steps, at safety rule {rule.name!r} ({place} of "
                    f"{len(self.mission.safety)}): it and the rules after it were not checked, "
                    "nor any phase's transitions", rule.guard_span)
                break
            if not facts.decided:
                continue
            if not facts.satisfiable:
                if id(facts.logic) not in self.explained:
                    out.append(Diagnostic("W303", "warning", f"safety rule {rule.name!r} is "
                                          "never true", rule.guard_span, "check the "
                                          "comparisons; the rule can never fire"))
            elif always:
                out.append(Diagnostic(
                    "W304", "warning", f"safety rule {rule.name!r} is always true: every phase "
                    f"it covers would leave for {rule.dest!r} at once", rule.guard_span,
                    "check the guard; a safety rule says when something has gone wrong"))
        return out

    # -- the phases -----------------------------------------------------------------------

    def phases(self) -> list[Diagnostic]:
        """Dead, never-true and overlapping transitions of every phase, in order."""
        out: list[Diagnostic] = []
        for number, (name, phase) in enumerate(self.mission.phases.items(), 1):
            if self.stop is not None:
                break
            ordered = self.mission.transitions_from(name)  # safety first, as the engine checks
            self.phase_left = PHASE_STEPS
            try:
                self.phase(phase, ordered, out)
            except _OutOfSteps as stop:
                place = stop.place
                t = ordered[place - 1]
                where = (f"at its transition to {t.dest!r} ({place} of {len(ordered)}): it and "
                         "the ones after it were not checked for shadowing or overlaps")
                if not stop.mission:
                    out.append(_stopped(f"the guard analysis of phase {name!r} stopped at its "
                                        f"limit of {PHASE_STEPS:,} steps, {where}", t.guard_span))
                    continue
                after = len(self.mission.phases) - number
                self.stop = _stopped(
                    f"the guard analysis stopped at the mission's limit of {ANALYSIS_STEPS:,} "
                    f"steps, in phase {name!r} {where}"
                    + (f", nor the {after} phase{'s' * (after != 1)} after it" if after else ""),
                    t.guard_span)
        return out

    def phase(self, phase: Phase, ordered: tuple[Transition, ...],
              out: list[Diagnostic]) -> None:
        """Check one phase's transitions, each against the ones before it, into ``out``.

        Each is checked in turn: never true (W303), shadowed by the earlier ones (W301),
        overlapping an earlier one (W302). The search for overlaps ends past
        :data:`MAX_OVERLAPS` pairs (a W307 says so).

        Raises:
            _OutOfSteps: With the place (from 1) of the transition where the steps ran out.
        """
        earlier: list[tuple[Transition, _Facts]] = []
        certain: list[Transition] = []  # the earlier guards that are always true
        by_class: dict[str, list[int]] = {}  # class -> the places in `earlier` that read it
        again: dict[int, list[Transition]] = {}  # the earlier ones of each guard (by its facts)
        own: list[tuple[Transition, _Facts]] = []  # the phase's own live transitions so far
        overlaps = 0
        for place, t in enumerate(ordered, 1):
            try:
                facts = self.facts(t.guard.logic)
                if not t.safety and not self.dead(t, facts, earlier, certain, by_class,
                                                  again.get(id(facts), []), out):
                    if overlaps <= MAX_OVERLAPS:
                        overlaps = self.overlaps(phase, t, facts, own, overlaps, out)
                    own.append((t, facts))
            except _OutOfSteps as stop:
                stop.place = place
                raise
            for c in facts.classes:
                by_class.setdefault(c, []).append(len(earlier))
            earlier.append((t, facts))
            again.setdefault(id(facts), []).append(t)
            if facts.certain:
                certain.append(t)

    def dead(self, t: Transition, facts: _Facts, earlier: list[tuple[Transition, _Facts]],
             certain: list[Transition], by_class: dict[str, list[int]],
             again: list[Transition], out: list[Diagnostic]) -> bool:
        """Whether ``t`` can never fire (never true, W303; shadowed, W301), said in ``out``.

        ``again`` are the earlier transitions with the very same guard: they shadow it.
        """
        if facts.decided and not facts.satisfiable:
            if id(facts.logic) not in self.explained:
                out.append(Diagnostic("W303", "warning", "the guard of the transition to "
                                      f"{t.dest!r} is never true", t.guard_span,
                                      "check the comparisons; this transition can never fire"))
            return True
        if again:
            self._shadowed(t, again[:MAX_BLAMED], len(again) > MAX_BLAMED, out)
            return True
        # An earlier guard that is always true shadows it. Otherwise only the earlier guards
        # that share a class with it can be true whenever it is: any other is not true while
        # its own signals are unknown, which constrains this one in no way. So only this
        # guard's classes are enumerated; the earlier guards' other atoms stay unknown.
        lists = [by_class.get(c, ()) for c in facts.classes]
        self.spend(1 + len(lists) + sum(len(places) for places in lists))
        related = sorted({i for places in lists for i in places})
        if not certain:
            if not related:
                return False
            analysis = self.analysis(facts, *(earlier[i][1] for i in related),
                                     within=facts.classes)
            if not analysis.decided or analysis.first_alone():
                return False
        self._shadowed(t, *self.blamed(facts, earlier, certain, related), out)
        return True

    @staticmethod
    def _shadowed(t: Transition, blamed: list[Transition], more: bool,
                  out: list[Diagnostic]) -> None:
        names = ", ".join([*(repr(e.name) if e.safety else f"to {e.dest!r}" for e in blamed),
                           *(["..."] if more else [])])
        out.append(Diagnostic(
            "W301", "warning", f"transition to {t.dest!r} can never fire: whenever its guard "
            f"is true, an earlier one is too ({names})", t.guard_span,
            "reorder the transitions, or tighten the earlier guard",
            tuple(Related(e.guard_span, "this earlier guard is true then") for e in blamed)))

    def blamed(self, facts: _Facts, earlier: list[tuple[Transition, _Facts]],
               certain: list[Transition], related: list[int]) -> tuple[list[Transition], bool]:
        """The earlier guards a W301 names, and whether there may be more than it names.

        Those that shadow it on their own; failing that, those of its classes that can be
        true together with it: :data:`MAX_BLAMED` at the most.
        """
        found = certain[:MAX_BLAMED]
        for k, i in enumerate(related):
            other, other_facts = earlier[i]
            if len(found) == MAX_BLAMED:
                return found, len(certain) > MAX_BLAMED or k < len(related)
            if not other_facts.certain and not self.analysis(facts, other_facts).first_alone():
                found.append(other)
        if found:
            return found, len(certain) > MAX_BLAMED
        for i in related:
            if len(found) == MAX_BLAMED:
                return found, True
            if self.analysis(facts, earlier[i][1]).both_true():
                found.append(earlier[i][0])
        return found, False

    def overlaps(self, phase: Phase, t: Transition, facts: _Facts,
                 own: list[tuple[Transition, _Facts]], found: int,
                 out: list[Diagnostic]) -> int:
        """Report the earlier live transitions whose guards can be true with ``t``'s (W302).

        Returns how many overlapping pairs the phase has now, past :data:`MAX_OVERLAPS` at
        the first one too many (reported as a W307). Two guards that share no class are true
        together exactly when each can be true at all; only the others are enumerated.
        """
        if not facts.satisfiable:
            return found  # too large to decide, so it claims nothing
        for first, first_facts in own:
            self.spend(1)
            if first.dest == t.dest or not first_facts.satisfiable:
                continue
            if first_facts.classes & facts.classes and not self.analysis(
                    first_facts, facts).both_true():
                continue
            if found == MAX_OVERLAPS:
                out.append(Diagnostic(
                    "W307", "warning", f"phase {phase.name!r} has more than {MAX_OVERLAPS} "
                    "pairs of overlapping guards; the overlap analysis stopped at the "
                    f"transition to {t.dest!r} on line {t.guard_span.line}, so the pairs after "
                    "it were not checked", phase.span,
                    "make the guards exclusive, then validate again for the rest"))
                return found + 1
            found += 1
            out.append(Diagnostic(
                "W302", "warning", f"the guards of the transitions to {first.dest!r} and "
                f"{t.dest!r} can both be true; the first listed wins",
                t.guard_span,
                f"if that is what you mean, say so with 'and not ({first.when})' on this "
                "guard (it then also waits while that guard is unknown); otherwise "
                "reorder the transitions",
                (Related(first.guard_span, f"the transition to {first.dest!r} comes "
                         "first"),), phase=phase.name))
        return found

    def never_true(self) -> set[int]:
        """The guards (by the id of their logic) the analysis found can never be true.

        A guard it did not reach, or could not decide, is not among them: only a proof makes a
        transition no way out of its phase.
        """
        return {key for key, facts in self.known.items() if facts.decided
                and not facts.satisfiable}

    def stopped(self) -> list[Diagnostic]:
        """The W307 that says where the mission's steps ran out, if they did."""
        return [] if self.stop is None else [self.stop]


def _stopped(message: str, span: Span) -> Diagnostic:
    return Diagnostic("W307", "warning", message, span, "split large phases or rules; a "
                      "mission of the usual size is analysed in full")


def _rule_checks(mission: Mission, *, structural_errors: bool) -> list[Diagnostic]:
    """Safety rules that leave the phase they lead to (W305)."""
    out: list[Diagnostic] = []
    for rule in mission.safety:
        # A misspelt except: would make this a consequence of an error already reported.
        if rule.dest in rule.applies_to and not structural_errors:
            out.append(Diagnostic(
                "W305", "warning", f"safety rule {rule.name!r} leaves {rule.dest!r}, the phase "
                "it leads to, so it would enter that phase again on every tick it holds",
                rule.span, f"add {rule.dest} to the rule's except:"))
    return out


def _range_checks(mission: Mission, table: SignalTable) -> tuple[list[Diagnostic], set[int]]:
    """Comparisons that their signal's range decides, and the guards holding them.

    The guards are given by the id of their logic, which a guard's copies share.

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
            bounds = table.range(atom.signal)
            verdict = _decided(atom, bounds)
            if verdict is None:
                continue
            explained.add(id(guard.logic))
            out.append(_range_diagnostic(atom, verdict, table, bounds[1], span))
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
    compare = COMPARISONS[atom.op]
    truths = {compare(v, b) for v in inside}
    return truths.pop() if len(truths) == 1 else None


def _range_diagnostic(atom: Atom, verdict: bool, table: SignalTable, high: float | None,
                      span: Span) -> Diagnostic:
    entry = table.get(atom.signal or "")
    assert entry is not None
    assert entry.signal is not None
    assert atom.bound is not None
    signal = entry.signal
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


def _size(logic: Logic) -> int:
    return 1 + sum(_size(a) for a in logic.args)


_FLAGS = ("localized", "coarse_done", "fine_done")  # what all_localized says of every target


def _classes(atom: Atom, table: SignalTable) -> tuple[str, ...]:
    """The coupling classes of an atom: atoms that :meth:`_Analysis._consistent` relates share one.

    A target's signals are related through it (``lost``, ``implies``); ``all_localized`` to
    ``next_target`` and to every target's ``localized``, ``coarse_done`` and ``fine_done``;
    the comparisons of any other signal only to each other, and an opaque atom to itself.
    """
    signal = atom.signal
    entry = table.get(signal) if signal else None
    if signal is None or entry is None or entry.signal is None:
        return ("atom:" + atom.key,)
    if entry.target is None:
        return ("signal:" + signal,)
    if _is_flag(entry):
        return ("target:" + entry.target, "signal:all_localized")
    return ("target:" + entry.target,)


def _is_flag(entry: Entry) -> bool:
    """Whether ``all_localized`` says something of the signal.

    It does of a target's ``localized``, ``coarse_done`` and ``fine_done``, and of every signal
    of ``next_target``, which exists only while some target is not localized.
    """
    assert entry.signal is not None
    if entry.target == "next_target":
        return True
    return (entry.target is not None and entry.target not in TARGET_ALIASES
            and entry.name.rpartition(".")[2] in _FLAGS)


def _eval(logic: Logic, values: dict[str, bool | None]) -> bool | None:
    """``logic``'s value under ``values``, in Kleene's logic (an atom left out is unknown)."""
    kind = logic.kind
    if kind == "const":
        return logic.value
    if kind == "atom":
        assert logic.atom is not None
        return values.get(logic.atom.key)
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


@dataclass
class _Group:
    """Atoms that are decided together, with their consistent truth assignments.

    A group is one boolean signal, the comparisons of one numeric signal, or one opaque atom.
    """

    keys: tuple[str, ...]
    choices: list[tuple[bool | None, ...]]


class _Analysis:
    """Every assignment of true, false or unknown to the atoms of some guards that holds.

    With ``within``, only the atoms of those classes (:func:`_classes`) are assigned; the
    others stay unknown. ``charge`` is told of the work as it is done, in steps (see
    :class:`_GuardAnalysis`), and may stop it by raising.
    """

    def __init__(self, table: SignalTable, *guards: Logic,
                 within: frozenset[str] | None = None,
                 charge: Callable[[int], None] = lambda steps: None) -> None:
        self.table = table
        self.guards = guards
        self.charge = charge
        self.sizes = [_size(g) for g in guards]
        charge(16 + sum(self.sizes))  # what setting up any analysis costs, and the guards' atoms
        atoms: dict[str, Atom] = {}
        for g in guards:
            for a in _atoms(g):
                if a.key not in atoms and (within is None or not within.isdisjoint(
                        _classes(a, table))):
                    atoms[a.key] = a
        self.atoms = atoms
        groups = self._groups()
        combinations = 1
        for group in groups or ():
            combinations *= len(group.choices)
            if combinations > MAX_COMBINATIONS:
                break
        self.groups = groups or []
        self.decided = groups is not None and combinations <= MAX_COMBINATIONS
        # What _consistent checks of each atom, looked up once: (key, owner, while tracked,
        # the siblings a true boolean implies, with the value it implies for each).
        self._rules: list[tuple[str, str | None, bool, tuple[tuple[str, bool], ...]]] = []
        for key, atom in atoms.items():
            entry = table.get(atom.signal) if atom.signal else None
            if entry is None or entry.signal is None:
                continue
            prefix = key.rsplit(".", 1)[0] + "."
            implies = (tuple((prefix + sibling, want)
                             for sibling, want in entry.signal.implies.items())
                       if atom.op is None else ())
            self._rules.append((key, entry.target, entry.signal.while_tracked, implies))
        self._flags = [key for key, atom in atoms.items()
                       if (entry := table.get(atom.signal or "")) is not None
                       and entry.signal is not None and entry.target != "next_target"
                       and _is_flag(entry)]

    def _groups(self) -> list[_Group] | None:
        """The atoms' groups; None if their choices combine in more than MAX_COMBINATIONS ways."""
        numeric: dict[str, list[Atom]] = {}
        groups: list[_Group] = []
        for a in self.atoms.values():
            if a.signal is not None and a.op is not None and a.bound is not None:
                numeric.setdefault(a.signal, []).append(a)
            else:
                groups.append(_Group((a.key,), [(T,), (F,), (U,)]))
        # Before building any numeric group, a lower bound of its choices: along increasing
        # values each order comparison changes once and never back, at its bound (two bounds
        # share the place only if no value lies between them), so k bounds make at least
        # k/2 + 1 choices, and unknown one more.
        combinations = 3 ** min(len(groups), 9)  # (3 ** 9 is past MAX_COMBINATIONS already)
        for atoms in numeric.values():
            ordered = {a.bound for a in atoms if a.op in ("<", "<=", ">", ">=")}
            combinations *= (len(ordered) + 1) // 2 + 2
            if combinations > MAX_COMBINATIONS:
                return None
        for atoms in numeric.values():
            groups.append(self._numeric(atoms))
        return groups

    def _numeric(self, atoms: list[Atom]) -> _Group:
        """The group of one numeric signal's comparisons.

        Its choices are their truths at each bound and in each interval the bounds make, within
        the signal's range (drone.battery is never 20), and all unknown.
        """
        bounds = sorted({a.bound for a in atoms if a.bound is not None})
        low, high = self.table.range(atoms[0].signal or "")  # the signal's own range
        values = sorted({math.nextafter(bounds[0], -math.inf), *bounds,
                         *(a + (b - a) / 2 for a, b in itertools.pairwise(bounds)),
                         math.nextafter(bounds[-1], math.inf),
                         *(v for v in (low, high) if v is not None)})
        n = len(values)
        self.charge(len(atoms) + n * len(atoms) // 16)
        at = {v: i for i, v in enumerate(values)}
        columns = []
        for a in atoms:
            assert a.bound is not None
            i = at[a.bound]
            if a.op == "<":
                column = [T] * i + [F] * (n - i)
            elif a.op == "<=":
                column = [T] * (i + 1) + [F] * (n - i - 1)
            elif a.op == ">":
                column = [F] * (i + 1) + [T] * (n - i - 1)
            elif a.op == ">=":
                column = [F] * i + [T] * (n - i)
            else:  # == and !=
                column = [a.op == "!="] * n
                column[i] = a.op == "=="
            columns.append(column)
        rows = [row for v, row in zip(values, zip(*columns, strict=True), strict=True)
                if (low is None or v >= low) and (high is None or v <= high)]
        choices: list[tuple[bool | None, ...]] = sorted(set(rows))
        return _Group(tuple(a.key for a in atoms), [*choices, tuple(U for _ in atoms)])

    def assignments(self, *, allow_unknown: bool = True) -> Iterator[dict[str, bool | None]]:
        if not self.decided:
            return
        steps = 1 + len(self._rules) + len(self.atoms) // 16
        for combo in itertools.product(*(g.choices for g in self.groups)):
            self.charge(steps)
            values: dict[str, bool | None] = {}
            for group, choice in zip(self.groups, combo, strict=True):
                values.update(zip(group.keys, choice, strict=True))
            if not allow_unknown and any(v is None for v in values.values()):
                continue
            if self._consistent(values):
                yield values

    def _consistent(self, values: dict[str, bool | None]) -> bool:
        known_owners: set[str] = set()
        for key, owner, tracked, implies in self._rules:
            value = values[key]
            if value is None:
                continue
            if owner is not None:
                known_owners.add(owner)
                if tracked and values.get(f"{owner}.lost", F) is True:
                    return False
            if value is True:
                for sibling, want in implies:
                    got = values.get(sibling, want)
                    if got is not None and got != want:
                        return False
        all_localized = values.get("all_localized")
        if "next_target" in known_owners and all_localized is True:
            return False  # a next target exists only while some target is unlocalized
        if values.get("next_target.localized") is True:
            return False
        return not (all_localized is True and any(values[key] is False for key in self._flags))

    def _true(self, i: int, values: dict[str, bool | None]) -> bool:
        self.charge(self.sizes[i])
        return _eval(self.guards[i], values) is True

    def never_true(self) -> bool:
        """The first guard is true under no assignment (False if undecided)."""
        return self.decided and not any(self._true(0, v) for v in self.assignments())

    def always_true(self) -> bool:
        """The first guard is true whenever every signal is known (False if undecided)."""
        return self.decided and all(self._true(0, v)
                                    for v in self.assignments(allow_unknown=False))

    def both_true(self) -> bool:
        """Some assignment makes every guard true (False if undecided)."""
        return self.decided and any(all(self._true(i, v) for i in range(len(self.guards)))
                                    for v in self.assignments())

    def first_alone(self) -> bool:
        """Some assignment makes the first guard true and none of the others.

        True if undecided: only a proof of the contrary makes a transition dead.
        """
        if not self.decided:
            return True
        # The others from the last: where guards widen one after the other (x < 1 m, then
        # x < 2 m, ...), the nearest is the likeliest to be true.
        rest = range(len(self.guards) - 1, 0, -1)
        return any(self._true(0, v) and not any(self._true(i, v) for i in rest)
                   for v in self.assignments())


# ---------------------------------------------------------------------------------------------
# The focus


def _reads_focus(guard: Guard) -> bool:
    return any(name.startswith("focus.") for name in guard.reads)


def phases_without_focus(mission: Mission) -> set[str]:
    """The phases that can be entered (or, the initial one, begun) before a focus is set."""
    if mission.initial not in mission.phases:
        return set()
    # Every phase in `lacking` can be entered (or, the initial one, begun) with no focus. A
    # transition's focus: sets it for good, so only transitions without one carry the lack.
    lacking = {mission.initial}
    stack = [mission.initial]
    while stack:
        for t in mission.transitions_from(stack.pop()):
            if t.focus is None and t.dest in mission.phases and t.dest not in lacking:
                lacking.add(t.dest)
                stack.append(t.dest)
    return lacking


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
