"""Clocks: the time a part reads and waits on, handed to it rather than read from the wall.

Parts that run threads against a real system (the MAVLink vehicle's reader, its setpoint
stream and watchdog, its waits for acknowledgements) take a :class:`Clock`. The default,
:data:`SYSTEM`, is the monotonic clock of the machine. A test hands in a :class:`ManualClock`
instead and moves it on by hand: a timeout of 3 s is then 3 s of the test's time, however
loaded the machine is, and a test can hold time still while it checks what happened.

The waits are those of :mod:`threading`, measured on the clock: :meth:`Clock.wait` waits on a
:class:`threading.Condition` that the caller holds, :meth:`Clock.sleep` until a
:class:`threading.Event` is set. Both return early when woken, as threading's do, so callers
loop on their predicate and the clock's :meth:`Clock.now` (as :meth:`Clock.wait_for` does).

The model is Sismic's injected clock (``sismic/clock/clock.py``): one protocol, a real clock,
and a clock a test sets.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import weakref
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["SYSTEM", "Clock", "ManualClock", "SystemClock"]


@runtime_checkable
class Clock(Protocol):
    """Seconds from an arbitrary start, never going back, and the waits measured on them."""

    def now(self) -> float:
        """The time, seconds."""

    def wait(self, condition: threading.Condition, timeout_s: float) -> None:
        """Wait on ``condition`` (held by the caller) until notified or ``timeout_s`` passes.

        Like :meth:`threading.Condition.wait`: the lock is released while waiting and held
        again on return, and a return does not mean the awaited thing happened.
        """

    def sleep(self, event: threading.Event, timeout_s: float) -> bool:
        """Sleep until ``event`` is set or ``timeout_s`` passes; whether it is set."""

    def wait_for(self, condition: threading.Condition, predicate: Callable[[], object],
                 timeout_s: float) -> bool:
        """Wait on ``condition`` (held) until ``predicate()``; whether it became true in time."""


class SystemClock:
    """The machine's monotonic clock (:func:`time.monotonic`)."""

    def now(self) -> float:
        """:func:`time.monotonic`."""
        return time.monotonic()

    def wait(self, condition: threading.Condition, timeout_s: float) -> None:
        """:meth:`threading.Condition.wait`, never longer than a day."""
        condition.wait(min(max(timeout_s, 0.0), 86400.0))

    def sleep(self, event: threading.Event, timeout_s: float) -> bool:
        """:meth:`threading.Event.wait`."""
        return event.wait(min(max(timeout_s, 0.0), 86400.0))

    def wait_for(self, condition: threading.Condition, predicate: Callable[[], object],
                 timeout_s: float) -> bool:
        """:meth:`threading.Condition.wait_for`."""
        return _wait_for(self, condition, predicate, timeout_s)

    def __repr__(self) -> str:
        return "SystemClock()"


SYSTEM = SystemClock()
"""The one real clock: what parts use unless they are handed another."""


class ManualClock:
    """A clock that moves only when told to (:meth:`advance`, :meth:`set`): for tests.

    Threads waiting on it (:meth:`wait`, :meth:`sleep`) wake whenever it moves and look at
    the new time; so does anything notified as usual. Besides the clock's own time, every
    wait also wakes at least every ``poll_s`` of real time, so that a thread blocked on a
    condition nobody notifies (a socket read elsewhere, say) still sees the clock move.

    Args:
        start_s: The time it starts at.
        poll_s: The longest a wait goes without looking at the clock, in real seconds.
    """

    def __init__(self, start_s: float = 0.0, poll_s: float = 0.005) -> None:
        if not math.isfinite(start_s):
            raise ValueError(f"start_s must be finite, not {start_s!r}")
        self._now = float(start_s)
        self._poll_s = float(poll_s)
        self._moved = threading.Condition()
        self._waiting: weakref.WeakSet[threading.Condition] = weakref.WeakSet()
        # Each sleeping loop's deadline, kept after it wakes until it sleeps again: a loop
        # that woke and has not yet done its work is overdue (see overdue()).
        self._sleepers: dict[int, float] = {}
        # Threads waiting on a condition (for something), with the clock's time they saw.
        self._in_wait: dict[int, float] = {}

    def now(self) -> float:
        """The time the test has set."""
        return self._now

    def advance(self, seconds: float) -> float:
        """Move the clock on by ``seconds`` (at least 0) and wake every wait; the new time."""
        if not (math.isfinite(seconds) and seconds >= 0.0):
            raise ValueError(f"a clock moves forward: {seconds!r}")
        return self.set(self._now + seconds)

    def set(self, now_s: float) -> float:
        """Move the clock to ``now_s`` (never back) and wake every wait; the new time."""
        if not (math.isfinite(now_s) and now_s >= self._now):
            raise ValueError(f"a clock moves forward: {now_s!r} is before {self._now!r}")
        with self._moved:
            self._now = float(now_s)
            self._moved.notify_all()
        for condition in list(self._waiting):
            # A waiter holds its condition only between checks; acquiring it briefly is
            # enough to wake it the next time it waits, and never deadlocks, since a waiter
            # never waits for the clock while holding anything of the test's.
            if condition.acquire(timeout=0.1):
                try:
                    condition.notify_all()
                finally:
                    condition.release()
        return self._now

    def wait(self, condition: threading.Condition, timeout_s: float) -> None:
        """Wait on ``condition`` until notified, the clock moves, or ``timeout_s`` passes."""
        if timeout_s <= 0.0:
            return
        me = threading.get_ident()
        self._waiting.add(condition)
        self._in_wait[me] = self._now
        try:
            condition.wait(self._poll_s)
        finally:
            self._in_wait.pop(me, None)

    def sleep(self, event: threading.Event, timeout_s: float) -> bool:
        """Sleep until ``event`` is set or the clock reaches ``now + timeout_s``."""
        me = threading.get_ident()
        with self._moved:
            deadline = self._now + max(timeout_s, 0.0)
            self._sleepers[me] = deadline
            try:
                while not event.is_set() and self._now < deadline:
                    self._moved.wait(self._poll_s)
            finally:
                if event.is_set() or sys.exc_info()[0] is not None:
                    del self._sleepers[me]  # the loop is ending
        return event.is_set()

    def blocked(self, thread: threading.Thread) -> bool:
        """Whether ``thread`` waits or sleeps on this clock, having seen its current time.

        A thread that was woken by a move and has not yet looked at the new time (it waits
        for its condition's lock, say) is not blocked: moving the clock again would skip
        past a deadline it has not seen.
        """
        ident = thread.ident
        if ident is None:
            return False
        with self._moved:
            return self._in_wait.get(ident) == self._now or (
                ident in self._sleepers and self._sleepers[ident] > self._now)

    def overdue(self) -> bool:
        """Whether a loop sleeping on this clock woke and has not gone back to sleep yet.

        A test that moves the clock waits until this is false before it moves it again, so
        that every periodic loop has done what was due (sent its message, say) at the time
        it was due, however slowly the machine schedules its thread. A loop that is waiting
        on a condition meanwhile (:meth:`wait`: for an acknowledgement, say) is not overdue:
        it waits for the test's next move.
        """
        with self._moved:
            return any(deadline <= self._now for thread, deadline in self._sleepers.items()
                       if thread not in self._in_wait)

    def wait_for(self, condition: threading.Condition, predicate: Callable[[], object],
                 timeout_s: float) -> bool:
        """Wait on ``condition`` until ``predicate()`` or the clock passes the timeout."""
        return _wait_for(self, condition, predicate, timeout_s)

    def __repr__(self) -> str:
        return f"ManualClock({self._now!r})"


def _wait_for(clock: Clock, condition: threading.Condition, predicate: Callable[[], object],
              timeout_s: float) -> bool:
    deadline = clock.now() + timeout_s
    while True:
        if predicate():
            return True
        left = deadline - clock.now()
        if left <= 0.0:
            return False
        clock.wait(condition, left)
