"""Every semantic check of a loaded mission, in the order their findings are reported."""

from __future__ import annotations

from collections.abc import Callable

from alligatr.errors import Diagnostic
from alligatr.mission.check.graph import focus_checks, graph_checks, rule_checks
from alligatr.mission.check.ranges import range_checks
from alligatr.mission.check.transitions import GuardAnalysis
from alligatr.mission.model import Mission, PluginRef
from alligatr.mission.signals import MISSION_TIME, SignalTable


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
    analysis = GuardAnalysis(mission, table)
    ranged, analysis.explained = range_checks(mission, table)
    out += ranged
    out += analysis.rules()
    out += analysis.phases()
    out += analysis.stopped()
    if not structural_errors:
        out += graph_checks(mission, analysis.never_true())
    out += rule_checks(mission, structural_errors=structural_errors)
    out += focus_checks(mission, follows_focus)
    return out
