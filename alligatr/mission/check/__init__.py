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

- :mod:`alligatr.mission.check.mission`: :func:`check_mission`, every check in the order its
  findings are reported.
- :mod:`alligatr.mission.check.graph`: unreachable phases (W201), phases without transitions
  of their own (W202) or from which only the time limit leads to a final phase (E207), safety
  rules that leave the phase they lead to (W305), and phases entered before a focus is set
  (W203).
- :mod:`alligatr.mission.check.ranges`: comparisons that their signal's range decides (W306).
- :mod:`alligatr.mission.check.transitions`: the guard checks of each safety rule and each
  phase's transitions (W301 to W304), within a budget of steps (W307).
- :mod:`alligatr.mission.check.analysis`: the exact analysis of some guards, every assignment
  of true, false or unknown to their atoms that the signal catalogue allows.
"""

from __future__ import annotations

from alligatr.mission.check.graph import phases_without_focus
from alligatr.mission.check.mission import check_mission

__all__ = ["check_mission", "phases_without_focus"]
