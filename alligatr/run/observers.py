"""A run's observers: everyone told of what the run does, and functions as an observer.

:class:`Observers` tells each of a run's :class:`~alligatr.api.RunObserver` in turn, in the
order they were given. :class:`Callbacks` makes an observer of plain functions, for a test or
a script that wants one or two events.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from alligatr.api import Observation, RunObserver, Setpoint, Sighting
from alligatr.engine.core import Change, Decision
from alligatr.operator import Record
from alligatr.run.result import RunResult

__all__ = ["Callbacks", "Observers"]


class Observers(RunObserver):
    """Several observers as one: each hook tells every observer, in order.

    Args:
        observers: The run's observers.
    """

    def __init__(self, observers: Iterable[RunObserver]) -> None:
        self.observers = tuple(observers)

    @contextlib.contextmanager
    def without(self, quiet: Iterable[RunObserver]) -> Iterator[None]:
        """For a while, tell every observer but those ``quiet``."""
        everyone, leave = self.observers, set(map(id, quiet))
        self.observers = tuple(o for o in everyone if id(o) not in leave)
        try:
            yield
        finally:
            self.observers = everyone

    def on_start(self, run: Any) -> None:  # noqa: D102 (the hooks are RunObserver's)
        for o in self.observers:
            o.on_start(run)

    def on_frame(self, sighting: Sighting) -> None:  # noqa: D102
        for o in self.observers:
            o.on_frame(sighting)

    def on_sightings(self, sightings: Sequence[Sighting], run: Any) -> None:  # noqa: D102
        for o in self.observers:
            o.on_sightings(sightings, run)

    def on_observations(self, observations: Sequence[Observation], run: Any) -> None:  # noqa: D102
        for o in self.observers:
            o.on_observations(observations, run)

    def on_tick(self, decision: Decision, run: Any) -> None:  # noqa: D102
        for o in self.observers:
            o.on_tick(decision, run)

    def on_change(self, change: Change, run: Any) -> None:  # noqa: D102
        for o in self.observers:
            o.on_change(change, run)

    def on_setpoint(self, setpoint: Setpoint) -> None:  # noqa: D102
        for o in self.observers:
            o.on_setpoint(setpoint)

    def on_vehicle_event(self, line: str) -> None:  # noqa: D102
        for o in self.observers:
            o.on_vehicle_event(line)

    def on_operator(self, record: Record) -> None:  # noqa: D102
        for o in self.observers:
            o.on_operator(record)

    def on_fault(self, line: str) -> None:  # noqa: D102
        for o in self.observers:
            o.on_fault(line)

    def on_end(self, result: RunResult, run: Any) -> None:  # noqa: D102
        for o in self.observers:
            o.on_end(result, run)


class Callbacks(RunObserver):
    """An observer made of functions, each called with what its hook is told.

    Args:
        on_change: Called with every phase change and the run, as it happens.
        on_fault: Called with every plugin fault, one line, as it is told.
        on_tick: Called after every planner tick with the engine's decision and the run.
        on_event: Called with each line the vehicle reports (mode changes, refusals, link).
        on_operator: Called with each operator command once it is carried out or refused.

    Attributes:
        change, fault, tick, event, operator: The functions, each None or replaceable.
    """

    def __init__(self, *, on_change: Callable[[Change, Any], None] | None = None,
                 on_fault: Callable[[str], None] | None = None,
                 on_tick: Callable[[Decision, Any], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 on_operator: Callable[[Record], None] | None = None) -> None:
        self.change, self.fault, self.tick = on_change, on_fault, on_tick
        self.event, self.operator = on_event, on_operator

    def on_change(self, change: Change, run: Any) -> None:  # noqa: D102
        if self.change is not None:
            self.change(change, run)

    def on_fault(self, line: str) -> None:  # noqa: D102
        if self.fault is not None:
            self.fault(line)

    def on_tick(self, decision: Decision, run: Any) -> None:  # noqa: D102
        if self.tick is not None:
            self.tick(decision, run)

    def on_vehicle_event(self, line: str) -> None:  # noqa: D102
        if self.event is not None:
            self.event(line)

    def on_operator(self, record: Record) -> None:  # noqa: D102
        if self.operator is not None:
            self.operator(record)
