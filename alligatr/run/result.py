"""What a run did: its result (each target's report is the simulation's scoring), its verdict."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from alligatr.engine.core import Change
from alligatr.operator import Record
from alligatr.sim.scoring import TargetReport

if TYPE_CHECKING:
    from alligatr.engine.core import Engine
    from alligatr.mission.model import Mission
    from alligatr.run.faults import FaultLog
    from alligatr.run.operating import OperatorCommands
    from alligatr.tracking import Tracker

__all__ = ["Overruns", "RunResult", "TargetReport", "verdict"]


@dataclass(frozen=True)
class Overruns:
    """A plugin's calls that overran their budget, over a run.

    Attributes:
        count: How many.
        longest_s: The longest, wall seconds.
        call: The call that took longest (``detect``, ``locate_frames``, ``step``, ...).
        budget_s: Its budget, wall seconds.
    """

    count: int
    longest_s: float
    call: str
    budget_s: float


@dataclass(frozen=True)
class RunResult:
    """What a run did.

    Attributes:
        success: The mission reached a final phase by its own transitions within its time
            limit, with every kind of data gathered.
        reason: Why not, or what completed.
        final_phase: The phase it ended in.
        duration_s: Simulated time from the first tick to the end.
        mission_time_s: Time from the first tick to the final phase (None if never).
        phases: Each phase visited, in order, with its entry and exit times.
        changes: Every phase change.
        targets: Each target's report.
        faults: Faults by plugin, overruns included.
        wall_s: Wall-clock seconds the run took.
        interrupted: Stopped by Ctrl-C.
        operator: Every operator command and what came of it.
        aborted: The operator aborted the mission.
        overruns: The plugins whose calls overran their budget (counted in ``faults`` too).
        suspended: Per phase, the seconds of it the mission did not fly, by why (see
            :func:`~alligatr.engine.core.suspension`): the link lost, the pilot flying, the
            operator's hover.
    """

    success: bool
    reason: str
    final_phase: str
    duration_s: float
    mission_time_s: float | None
    phases: tuple[tuple[str, float, float], ...]
    changes: tuple[Change, ...]
    targets: tuple[TargetReport, ...]
    faults: Mapping[str, int]
    wall_s: float
    interrupted: bool = False
    operator: tuple[Record, ...] = ()
    aborted: bool = False
    overruns: Mapping[str, Overruns] = field(default_factory=dict)
    suspended: Mapping[str, Mapping[str, float]] = field(default_factory=dict)


def verdict(mission: Mission, engine: Engine, tracker: Tracker, *, start_s: float,
            end_s: float, finished_at: float | None, interrupted: bool, failure: str,
            stopped: str, cause: str, faults: FaultLog, operator: OperatorCommands,
            reports: tuple[TargetReport, ...], wall_s: float,
            suspended: Mapping[str, Mapping[str, float]], home_grace_s: float) -> RunResult:
    """The run's result: its phases, faults and reports, and the verdict on them.

    Success only for a mission complete with its data.

    Args:
        mission: The mission flown.
        engine: Its engine, at the end.
        tracker: Its tracks, at the end.
        start_s: The first tick's time on the run's clock.
        end_s: The last moment's time.
        finished_at: When the mission reached a final phase, or None if it never did.
        interrupted: Stopped by Ctrl-C or a signal.
        failure: The vehicle's word that the flight could not go on, or "".
        stopped: Why the loop stopped: home, landed, limit, aborted, failure, or "".
        cause: What took the vehicle from the mission, or "".
        faults: The run's faults (the stall an overrun caused among them).
        operator: The operator's commands.
        reports: Each target's report.
        wall_s: Wall seconds the run took.
        suspended: Per phase, the seconds it was suspended, by kind.
        home_grace_s: How long the run may go on after the time limit, to fly home.
    """
    phases: list[tuple[str, float, float]] = []
    entered, current = start_s, mission.initial
    for c in engine.changes:
        phases.append((c.source, entered, c.time_s))
        entered, current = c.time_s, c.dest
    phases.append((current, entered, end_s))
    counts = dict(faults.counts)
    for plugin, count in engine.faults.items():
        counts[plugin] = counts.get(plugin, 0) + count
    timed_out = any(c.safety and c.reason == "time_limit" for c in engine.changes)
    gathered = tracker.all_localized() and tracker.joint_s >= mission.collection.joint_s
    if cause and faults.stall:  # the copter is still not the mission's
        cause = f"{faults.stall}; then {cause}"
    besides = f"; {cause}" if cause else ""
    phase = engine.phase
    if interrupted:
        success, reason = False, f"interrupted in {phase}"
    elif failure:
        success, reason = False, f"{failure}, in {phase}"
    elif operator.aborted_at is not None:
        success, reason = False, f"aborted by the operator in {phase}"
    elif finished_at is None and stopped == "landed":
        success, reason = False, (f"landed in {phase}, before the mission was done: "
                                  + (cause or "the copter was disarmed"))
    elif finished_at is None and stopped == "limit":
        success, reason = False, (
            f"out of time in {phase}: the run's limit passed (the mission's "
            f"{mission.mission_time_s:g} s and {home_grace_s:g} s to fly home){besides}")
    elif finished_at is None:
        success, reason = False, f"never reached a final phase (last: {phase}){besides}"
    elif timed_out:
        success, reason = False, "the time limit ended the mission before it was done" + besides
    elif not gathered:
        success, reason = False, f"reached {phase} without all the data"
    else:
        success, reason = True, f"complete in {finished_at - start_s:.1f} s, all data gathered"
    return RunResult(success, reason, phase, end_s - start_s,
                     None if finished_at is None else finished_at - start_s, tuple(phases),
                     tuple(engine.changes), reports, counts, wall_s, interrupted,
                     tuple(operator.log), operator.aborted_at is not None,
                     dict(faults.overruns),
                     {p: dict(kinds) for p, kinds in suspended.items()})
