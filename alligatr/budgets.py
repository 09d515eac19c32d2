"""How long one call into a plugin may take: its budget, in wall seconds.

The run calls its plugins in the planner's thread: a motion primitive's ``start``, ``step`` and
``stop`` inside the tick, a localizer's batch before it, and (in a simulated run on rendered
frames) every detector on every frame between ticks. Real cameras' detectors run in their own
worker (:mod:`alligatr.capture`) and delay only their own frames. A call that returns, but
took longer than its budget, is a fault of the plugin, of its own kind (an overrun): counted
under the plugin's name with the exceptions and bad outputs, told, and in the summary. What
the call returned is kept: it is late, not wrong. The run cannot cut a call short; a
plugin that never returns stops the planner, and on a live vehicle the vehicle's own watchdog
then hands the copter to the mission's ``operator.on_crash`` mode.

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
from dataclasses import dataclass

__all__ = ["MIN_BUDGET_S", "Budgets", "format_s"]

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
