"""The run's clocks: a simulation stepped from event to event, or the autopilot's own time.

The loop asks its :class:`~alligatr.api.RunClock` for the first tick's time and, before each
event (a camera frame or a planner tick), to bring the run to that moment. Whatever else is
simulated moves with it (the ground vehicles' world, stepped by both clocks), so the loop
never asks whether the flight is real.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from alligatr.api import RunClock

__all__ = ["POLL_S", "AutopilotClock", "SteppedClock"]

US = 1_000_000
#: How often a run on a live vehicle looks at the autopilot's clock, seconds.
POLL_S = 0.0005

#: Something the run steps in time: a simulated vehicle's physics, the world's vehicles.
Stepper = Callable[[float], None]


class SteppedClock(RunClock):
    """A simulated run's time: nothing moves until the clock steps it.

    Args:
        steppers: What moves with the run's time, each stepped by the seconds since the last
            event, in this order (the simulated vehicle, then the world).
        speed: Simulated seconds per wall second, or None for as fast as the CPU allows.
        wall: The wall clock the pacing reads (:func:`time.monotonic`).
    """

    def __init__(self, steppers: Sequence[Stepper], speed: float | None = None,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self._steppers = tuple(steppers)
        self._speed = speed
        self._wall = wall
        self._wall0 = wall()
        self._now_us = 0
        self.pace = "as fast as possible" if speed is None else f"{speed:g}x real time"

    def start_us(self) -> int:
        """A simulation starts at 0; the pace counts from now (not from a wait for start)."""
        self._now_us = 0
        self._wall0 = self._wall()
        return 0

    def resume_us(self, last_us: int) -> int:
        """A resumed simulation goes on from its last recorded tick, with no gap."""
        self._now_us = last_us
        self._wall0 = self._wall() - (0.0 if self._speed is None
                                      else last_us / US / self._speed)
        return last_us

    def advance_to(self, time_us: int) -> None:
        """Step everything to ``time_us``; with a speed, first wait for the wall to catch up.

        Pacing only waits, so a paced run does what an unpaced one of the same seed does.
        """
        if time_us <= self._now_us:
            return
        if self._speed is not None:
            ahead = time_us / US / self._speed - (self._wall() - self._wall0)
            if ahead > 0:
                time.sleep(ahead)
        dt = (time_us - self._now_us) / US
        self._now_us = time_us
        for step in self._steppers:
            step(dt)


class AutopilotClock(RunClock):
    """A live run's time: the autopilot's clock, which runs by itself; the run waits for it.

    Args:
        now_s: The vehicle's clock (its ``time_s``: the autopilot's ``time_boot_ms``).
        steppers: What is simulated beside the real vehicle (the world its simulated cameras
            look at), stepped by the seconds since the last event.
    """

    pace = "at the autopilot's pace"

    def __init__(self, now_s: Callable[[], float], steppers: Sequence[Stepper] = ()) -> None:
        self._now_s = now_s
        self._steppers = tuple(steppers)
        self._now_us = 0

    def start_us(self) -> int:
        """The autopilot's time at the launch."""
        self._now_us = round(self._now_s() * US)
        return self._now_us

    def resume_us(self, last_us: int) -> int:
        """The autopilot's time now, after a flight it flew until ``last_us``.

        What is simulated beside it moves on from ``last_us`` (the reboot's gap too).

        Raises:
            VehicleError: The autopilot's clock is behind the flight's: it restarted, and the
                flight cannot be resumed.
        """
        from alligatr.errors import VehicleError

        now_us = round(self._now_s() * US)
        if now_us < last_us:
            raise VehicleError(
                f"the autopilot's clock ({now_us / US:.1f} s) is behind the flight's "
                f"({last_us / US:.1f} s): the autopilot restarted since, so its flight cannot "
                "be resumed; start a new one")
        self._now_us = last_us
        return now_us

    def advance_to(self, time_us: int) -> None:
        """Wait until the autopilot's clock has passed ``time_us``, then step the simulation."""
        if time_us <= self._now_us:
            return
        until = time_us / US
        while self._now_s() < until:
            time.sleep(POLL_S)
        dt = (time_us - self._now_us) / US
        self._now_us = time_us
        for step in self._steppers:
            step(dt)
