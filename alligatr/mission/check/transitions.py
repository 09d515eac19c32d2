"""The guard checks of a mission's safety rules and of each phase's transitions.

Transitions that can never fire, because their guard is never true (W303) or because an earlier
guard is true whenever theirs is (W301), pairs of transitions to different phases whose guards
can both be true (W302), and safety rules that are never or always true (W303, W304). Each
question is put to an exact :class:`~alligatr.mission.check.analysis.Analysis`; the whole
analysis of a mission has a budget of steps, and where it stops, or where a phase has too many
overlapping pairs to list, a W307 says what was left unchecked.
"""

from __future__ import annotations

from dataclasses import dataclass

from alligatr.errors import Diagnostic, Related, Span
from alligatr.mission.check.analysis import Analysis, atoms_of, classes_of, evaluate
from alligatr.mission.guards import Atom, Logic
from alligatr.mission.model import Mission, Phase, Transition
from alligatr.mission.signals import SignalTable

# The steps the guard analysis may take (see GuardAnalysis), in one phase and in the whole
# mission: about a third of a second and about a second. The reference mission takes about
# 2,500; where a mission needs more, a W307 says where the analysis stopped.
PHASE_STEPS = 300_000
ANALYSIS_STEPS = 1_000_000
# Overlapping pairs (W302) reported per phase: past these the search stops, with a W307.
MAX_OVERLAPS = 10
# Earlier guards a W301 names as those that shadow the transition, at the most.
MAX_BLAMED = 5


@dataclass
class _Facts:
    """What the analysis knows of one guard on its own (see :meth:`GuardAnalysis.facts`).

    ``classes`` are the coupling classes of its atoms (:func:`classes_of`): two guards with none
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


class GuardAnalysis:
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
        # decides (W306, said by range_checks): their being never true is not said again.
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

    def analysis(self, *facts: _Facts, within: frozenset[str] | None = None) -> Analysis:
        """The analysis of these guards, its work paid for as it is done."""
        return Analysis(self.table, *(f.logic for f in facts), within=within, charge=self.spend)

    def facts(self, logic: Logic) -> _Facts:
        """The facts of one guard, found once per mission (a rule's guard stands in each phase)."""
        known = self.known.get(id(logic))
        if known is None:
            atoms: dict[str, Atom] = {}
            for a in atoms_of(logic):
                atoms.setdefault(a.key, a)
            classes = frozenset(c for a in atoms.values() for c in classes_of(a, self.table))
            known = _Facts(logic, atoms, classes, evaluate(logic, {}) is True)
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
