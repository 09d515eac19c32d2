"""The checks of the phase graph: where the transitions lead, and what they carry there.

Unreachable phases (W201), phases from which no final phase can be reached but by the time
limit (E207) or that only the safety rules leave (W202), safety rules that leave the phase they
lead to (W305), and phases that rely on the focus but may be entered before one is set (W203).
A transition the guard analysis proved can never fire is no way out of its phase.
"""

from __future__ import annotations

from collections.abc import Callable

from alligatr.errors import Diagnostic
from alligatr.mission.guards import Guard
from alligatr.mission.model import Mission, PluginRef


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


def graph_checks(mission: Mission, never: set[int]) -> list[Diagnostic]:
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


def rule_checks(mission: Mission, *, structural_errors: bool) -> list[Diagnostic]:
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


def focus_checks(mission: Mission,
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
