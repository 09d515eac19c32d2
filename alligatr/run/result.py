"""What a run did: its result, each target's report, the plugins that overran their budget."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from alligatr.engine.core import Change
from alligatr.operator import Record

__all__ = ["Overruns", "RunResult", "TargetReport"]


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
class TargetReport:
    """One target at the end of a run.

    Attributes:
        name: The target.
        data_s: Seconds of data gathered, by kind.
        estimates: The batch estimate of each kind's data, (x, y, predicted 2DRMS), or None.
        errors_m: Each estimate's horizontal distance from the ground truth (the vehicle's
            true position averaged over the data's times).
        observations: How many observations each kind holds.
    """

    name: str
    data_s: Mapping[str, float]
    estimates: Mapping[str, tuple[float, float, float] | None]
    errors_m: Mapping[str, float | None]
    observations: Mapping[str, int]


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
