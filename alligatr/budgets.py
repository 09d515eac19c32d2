"""How long one call into a plugin may take: its budget, in wall seconds.

The run calls its plugins in the planner's thread: a motion primitive's ``start``, ``step`` and
``stop`` inside the tick, a localizer's batch before it, and (in a simulated run on rendered
frames) every detector on every frame between ticks. Real cameras' detectors run in their own
worker (:mod:`alligatr.perception.capture`) and delay only their own frames. A call that
returns, but took longer than its budget, is a fault of the plugin, of its own kind (an
overrun): counted under the plugin's name with the exceptions and bad outputs, told, and in
the summary. What the call returned is kept: it is late, not wrong. The run cannot cut a call
short; a plugin that never returns stops the planner, and on a live vehicle the vehicle's own
watchdog then hands the copter to the mission's ``operator.on_crash`` mode.

Every such call goes through :func:`call_timed` (the sensor pipeline's detectors and
localizers, the run loop's motion primitives): it gives what the call returned, what it raised
and its overrun, a :class:`Fault`, the record of a plugin's failure that the pipeline and the
run count and report. A call the run's own interrupt cuts short past its budget carries its
overrun on the interrupt (:func:`overruns_cut_short`).

Each budget is one planner tick (the mission's ``planner.rate``; 0.5 s at the reference
mission's 2 Hz), and never under :data:`MIN_BUDGET_S`:

- a motion's call is made within the tick: one that takes a whole tick delays the next, and
  three in a row are the MAVLink vehicle's watchdog (``planner_timeout``, three ticks at least);
- a localizer places a whole tick's frames in one batched call, the tick's work;
- a detector that takes a whole tick on one frame gives the tracker at most a frame a tick
  where the camera gives fifteen (30 Hz at 2 Hz), and cannot keep up on a real flight.

The built-in plugins take far less, so that an overrun always means a broken or far too slow
plugin, never a loaded machine: on a rendered 1280 x 720 frame with both cores of the test
machine busy, ``aruco`` takes 10 ms (45 ms at worst), ``blob`` 2 ms (16 ms), a tick's
localizer batch under 1 ms (20 ms at its first call), a motion's step under 0.1 ms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from alligatr.errors import plugins_fault

__all__ = ["MIN_BUDGET_S", "Budgets", "Fault", "call_timed", "format_s", "overruns_cut_short"]

#: The least any budget is, seconds, however fast the planner ticks (its rate goes up to
#: 100 Hz): a fault must mean a plugin too slow to fly with, not a planner tuned faster than a
#: detector can read a full frame (``aruco`` at 2304 x 1296 takes some 40 ms).
MIN_BUDGET_S = 0.1


@dataclass(frozen=True)
class Budgets:
    """How long one call of each kind may take, wall seconds (math.inf: never an overrun).

    The defaults are the reference mission's planner tick; a run takes its mission's
    (:meth:`per_tick`).

    Attributes:
        detect_s: A detector's ``detect`` on one frame (or on its search windows).
        locate_s: A localizer's call: ``locate_frames`` on a tick's frames, ``locate`` on one
            frame's detections, ``accepts`` on one detection.
        motion_s: A motion primitive's ``start``, ``step`` or ``stop``.
    """

    detect_s: float = 0.5
    locate_s: float = 0.5
    motion_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("detect_s", "locate_s", "motion_s"):
            value = getattr(self, name)
            if not value > 0.0:  # NaN too
                raise ValueError(f"a budget is a time above 0, not {name}={value!r}")

    @classmethod
    def per_tick(cls, rate_hz: float) -> Budgets:
        """One planner tick at ``rate_hz`` for every kind, :data:`MIN_BUDGET_S` at least."""
        tick_s = max(1.0 / rate_hz, MIN_BUDGET_S) if rate_hz > 0.0 else math.inf
        return cls(tick_s, tick_s, tick_s)


def format_s(seconds: float) -> str:
    """A duration for a person, without its unit: ``10.0``, ``0.52``, ``0.003``."""
    if seconds >= 1.0 or seconds == 0.0:
        return f"{seconds:.1f}"
    return f"{seconds:.2g}" if seconds < 0.01 else f"{seconds:.2f}"


@dataclass(frozen=True)
class Fault:
    """A plugin that failed on one frame, or one of its calls that overran its budget.

    Attributes:
        plugin: The plugin's name, as the mission names it.
        stage: ``"detect"`` or ``"locate"``; for an overrun, the call that overran
            (``detect``, ``locate``, ``locate_frames``, ``accepts``; a motion's ``start``,
            ``step``, ``stop``).
        message: What went wrong, one line.
        time_s: The frame's time.
        took_s: An overrun's duration, wall seconds; None for any other fault.
        budget_s: The budget it overran, wall seconds; None for any other fault.
    """

    plugin: str
    stage: str
    message: str
    time_s: float
    took_s: float | None = None
    budget_s: float | None = None

    @property
    def overran(self) -> bool:
        """One of the plugin's calls took longer than its budget (returned, or cut short)."""
        return self.took_s is not None

    @classmethod
    def overrun(cls, plugin: str, stage: str, time_s: float, took_s: float, budget_s: float,
                *, interrupted: bool = False) -> Fault:
        """``plugin``'s call ``stage`` took ``took_s``, over its ``budget_s``.

        ``interrupted``: the run's own interrupt cut the call short after ``took_s``.
        """
        took = (f"ran {format_s(took_s)} s until the run was interrupted" if interrupted
                else f"took {format_s(took_s)} s")
        return cls(plugin, stage, f"{took}, over its {budget_s:g} s budget", time_s, took_s,
                   budget_s)


def call_timed(clock: Callable[[], float], budget_s: float, plugin: str, call: str,
               time_s: float, function: Callable[..., Any], *args: Any
               ) -> tuple[Any, BaseException | None, Fault | None]:
    """``function(*args)``, a call into ``plugin``, timed on ``clock`` against ``budget_s``.

    Returns its result (None if it raised), what it raised (the plugin's fault, to contain),
    and its overrun, if it took longer than ``budget_s``. The run's own interrupt
    (:func:`~alligatr.errors.plugins_fault`) goes through, carrying the overrun of a call it
    cut short past its budget for the run to count (:func:`overruns_cut_short`).
    """
    began = clock()
    try:
        result, error = function(*args), None
    except BaseException as exc:
        if not plugins_fault(exc):
            ran_s = clock() - began
            if ran_s > budget_s:
                exc._alligatr_cut_short = [  # type: ignore[attr-defined]
                    *overruns_cut_short(exc),
                    Fault.overrun(plugin, call, time_s, ran_s, budget_s, interrupted=True)]
            raise
        result, error = None, exc
    took_s = clock() - began
    overrun = (Fault.overrun(plugin, call, time_s, took_s, budget_s) if took_s > budget_s
               else None)
    return result, error, overrun


def overruns_cut_short(exc: BaseException) -> list[Fault]:
    """The overruns of the plugin calls that the run's own interrupt ``exc`` cut short."""
    return list(getattr(exc, "_alligatr_cut_short", ()))
