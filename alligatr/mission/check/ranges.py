"""Comparisons that their signal's range decides (W306).

``drone.battery < 20`` is true whenever the battery is known (a fraction, from 0 to 1), and
``held(c, 1e9 s)`` never is in a mission with a time limit: the catalogue's ranges, and the
mission's time limit, decide them before any flight.
"""

from __future__ import annotations

import re

from alligatr.errors import Diagnostic, Span
from alligatr.mission.check.analysis import atoms_of
from alligatr.mission.guards import COMPARISONS, Atom, Guard
from alligatr.mission.model import Mission
from alligatr.mission.signals import MISSION_TIME, NumType, SignalTable
from alligatr.units import format_quantity


def range_checks(mission: Mission, table: SignalTable) -> tuple[list[Diagnostic], set[int]]:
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
        for atom in atoms_of(guard.logic):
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
