"""A phase's motion primitive, each of the engine's calls into it timed against its budget."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from alligatr.api import MotionContext
from alligatr.budgets import Fault, call_timed

__all__ = ["TimedMotion"]


class TimedMotion:
    """A phase's motion primitive as the engine sees it: each call timed against its budget.

    The engine reads no clock, so the run times the primitive here, around each call the
    engine makes; what the call returns or raises passes through to the engine as it came
    (the engine contains it). An overrun goes to ``overran``, stamped with the run's ``now``.
    Anything else is the primitive's own (its attributes, as a test reads them).
    """

    def __init__(self, name: str, plugin: Any, budget_s: float, clock: Callable[[], float],
                 now: Callable[[], float], overran: Callable[[Fault], None]) -> None:
        self._name, self._plugin, self._budget_s = name, plugin, budget_s
        self._clock, self._now, self._overran = clock, now, overran

    def __getattr__(self, attribute: str) -> Any:
        plugin = self.__dict__.get("_plugin")  # (none yet in a copy being made)
        if plugin is None:
            raise AttributeError(attribute)
        return getattr(plugin, attribute)

    def _timed(self, call: str, *args: Any) -> Any:
        result, error, overrun = call_timed(self._clock, self._budget_s, self._name, call,
                                            self._now(), getattr(self._plugin, call), *args)
        if overrun is not None:
            self._overran(overrun)
        if error is not None:
            raise error
        return result

    def start(self, ctx: MotionContext) -> Any:
        """The primitive's ``start``, timed."""
        return self._timed("start", ctx)

    def step(self, ctx: MotionContext) -> Any:
        """The primitive's ``step``, timed."""
        return self._timed("step", ctx)

    def stop(self) -> Any:
        """The primitive's ``stop``, timed."""
        return self._timed("stop")
