"""The run's former home, kept so that code written against it keeps working.

The run loop is :mod:`alligatr.run` now; this module gives its names the places they had:
:class:`SimulatedRun` is a :class:`~alligatr.run.Run` whose events go to functions
(``on_change``, ``on_tick``, ...), as they did. New code imports from :mod:`alligatr.run`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from alligatr.api import RunObserver
from alligatr.engine.core import Change, Decision
from alligatr.mission.model import Mission
from alligatr.operator import Record
from alligatr.registry import Registry
from alligatr.run import Callbacks, Overruns, Run, RunOptions, RunResult, TargetReport
from alligatr.run.loop import HOME_GRACE_S, HOME_RADIUS_M, LANDED_FOR_S, TELEMETRY_PERIOD_S

__all__ = ["HOME_GRACE_S", "HOME_RADIUS_M", "LANDED_FOR_S", "TELEMETRY_PERIOD_S", "Overruns",
           "RunOptions", "RunResult", "SimulatedRun", "TargetReport"]


class SimulatedRun(Run):
    """A :class:`~alligatr.run.Run` told of its events through functions.

    Args:
        mission: The loaded mission.
        options: How to run.
        registry: Where plugins come from.
        on_change: Called with every phase change and the run, as it happens.
        on_fault: Called with every plugin fault as it is told, one line.
        on_tick: Called after every planner tick with the engine's decision and the run.
        on_event: Called with each line the vehicle reports.
        on_operator: Called with each operator command once it is carried out or refused.
        observers: Further observers, told after the functions.
        plugin_clock: What plugin calls are timed on, seconds.
    """

    def __init__(self, mission: Mission, options: RunOptions | None = None,
                 registry: Registry | None = None, *,
                 on_change: Callable[[Change, Any], None] | None = None,
                 on_fault: Callable[[str], None] | None = None,
                 on_tick: Callable[[Decision, Any], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 on_operator: Callable[[Record], None] | None = None,
                 observers: Iterable[RunObserver] = (),
                 plugin_clock: Callable[[], float] = time.perf_counter) -> None:
        callbacks = Callbacks(on_change=on_change, on_fault=on_fault, on_tick=on_tick,
                              on_event=on_event, on_operator=on_operator)
        super().__init__(mission, options, registry, observers=[callbacks, *observers],
                         plugin_clock=plugin_clock)

