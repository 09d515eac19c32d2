"""The run's former home, kept so that code written against it keeps working.

The run loop is :mod:`alligatr.run` now. :class:`SimulatedRun` is a :class:`~alligatr.run.Run`
whose events go to functions (``on_change``, ``on_tick``, ``on_fault``, ``on_event``,
``on_operator``), given to the constructor or assigned later, as they were; ``operator_log``,
``overruns`` and ``live`` read as they did. What it does not keep: the run's private parts
(``faults`` is the run's :class:`~alligatr.run.faults.FaultLog`, its counts in ``counts``),
and the printer's old method names. New code imports from :mod:`alligatr.run`.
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
from alligatr.run.clocks import SteppedClock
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
        self._callbacks = callbacks
        super().__init__(mission, options, registry, observers=[callbacks, *observers],
                         plugin_clock=plugin_clock)

    # The functions, assignable after construction as they were.

    on_change = property(lambda self: self._callbacks.change,
                         lambda self, f: setattr(self._callbacks, "change", f))
    on_fault = property(lambda self: self._callbacks.fault,
                        lambda self, f: setattr(self._callbacks, "fault", f))
    on_tick = property(lambda self: self._callbacks.tick,
                       lambda self, f: setattr(self._callbacks, "tick", f))
    on_event = property(lambda self: self._callbacks.event,
                        lambda self, f: setattr(self._callbacks, "event", f))
    on_operator = property(lambda self: self._callbacks.operator,
                           lambda self, f: setattr(self._callbacks, "operator", f))

    @property
    def operator_log(self) -> list[Record]:
        """Every operator command and what came of it."""
        return self.operator.log

    @property
    def overruns(self) -> dict[str, Overruns]:
        """The plugins whose calls overran their budget."""
        return self.faults.overruns

    @property
    def live(self) -> bool:
        """Whether the vehicle keeps its own clock, which the run follows."""
        return not isinstance(self.clock, SteppedClock)

