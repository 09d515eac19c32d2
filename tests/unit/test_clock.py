"""alligatr.clock: the real clock, and the manual one the MAVLink tests hand the vehicle."""

from __future__ import annotations

import threading
import time

import pytest

from alligatr.clock import SYSTEM, ManualClock


def _until(condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.001)


def test_the_system_clock_is_monotonic_and_its_waits_return() -> None:
    a = SYSTEM.now()
    assert SYSTEM.now() >= a
    condition = threading.Condition()
    with condition:
        SYSTEM.wait(condition, 0.0)  # returns at once
        assert SYSTEM.wait_for(condition, lambda: True, 5.0)
        assert not SYSTEM.wait_for(condition, lambda: False, 0.0)
    assert SYSTEM.sleep(threading.Event(), 0.0) is False


def test_a_manual_clock_moves_only_forward_and_only_when_told() -> None:
    clock = ManualClock(10.0)
    assert clock.now() == 10.0
    assert clock.advance(0.5) == 10.5
    assert clock.set(12.0) == 12.0
    for bad in (lambda: clock.advance(-1.0), lambda: clock.set(11.0),
                lambda: clock.advance(float("nan"))):
        with pytest.raises(ValueError, match="forward"):
            bad()
    with pytest.raises(ValueError, match="finite"):
        ManualClock(float("inf"))


def test_a_sleep_ends_when_the_clock_reaches_its_deadline_not_before() -> None:
    clock = ManualClock()
    stop = threading.Event()
    woke: list[float] = []

    def loop() -> None:
        clock.sleep(stop, 1.0)
        woke.append(clock.now())
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    _until(lambda: clock.blocked(thread))
    clock.advance(0.6)
    time.sleep(0.05)  # many of its polls: it must still sleep
    assert woke == []
    assert clock.blocked(thread)
    clock.advance(0.4)
    thread.join(5.0)
    assert woke == [1.0]


def test_a_sleep_ends_at_once_when_its_event_is_set() -> None:
    clock = ManualClock()
    stop = threading.Event()
    box: list[bool] = []
    thread = threading.Thread(target=lambda: box.append(clock.sleep(stop, 100.0)), daemon=True)
    thread.start()
    _until(lambda: clock.blocked(thread))
    stop.set()
    thread.join(5.0)
    assert box == [True]
    assert clock.now() == 0.0


def test_wait_for_times_out_on_the_clock_and_sees_a_notified_predicate() -> None:
    clock = ManualClock()
    condition = threading.Condition()
    flag: list[bool] = []
    results: list[tuple[bool, float]] = []

    def waiter() -> None:
        with condition:
            results.append((clock.wait_for(condition, lambda: bool(flag), 2.0), clock.now()))
    thread = threading.Thread(target=waiter, daemon=True)
    thread.start()
    _until(lambda: clock.blocked(thread))
    clock.advance(1.0)
    _until(lambda: clock.blocked(thread))
    assert results == []
    clock.advance(1.0)
    thread.join(5.0)
    assert results == [(False, 2.0)]

    thread = threading.Thread(target=waiter, daemon=True)
    thread.start()
    _until(lambda: clock.blocked(thread))
    with condition:
        flag.append(True)
        condition.notify_all()
    thread.join(5.0)
    assert results[-1] == (True, 2.0)  # no time passed


def test_a_waiter_woken_by_a_move_is_not_blocked_until_it_has_seen_the_new_time() -> None:
    # A test that moves the clock whenever the vehicle is blocked must not skip a deadline
    # the vehicle has not looked at: after a move, blocked() waits for the waiter to look.
    clock = ManualClock(poll_s=0.005)
    condition = threading.Condition()  # reentrant: the test may hold it while it moves
    seen: list[float] = []

    def waiter() -> None:
        with condition:
            while clock.now() < 1.0:
                seen.append(clock.now())
                clock.wait(condition, 1.0 - clock.now())
    thread = threading.Thread(target=waiter, daemon=True)
    thread.start()
    _until(lambda: clock.blocked(thread))
    with condition:  # the waiter, woken by the move, cannot take its lock back yet
        clock.advance(0.5)
        time.sleep(0.02)
        assert not clock.blocked(thread)  # it has not seen 0.5
    _until(lambda: clock.blocked(thread))
    assert seen[-1] == 0.5
    clock.advance(0.5)
    thread.join(5.0)
    assert not thread.is_alive()


def test_overdue_holds_while_a_woken_loop_has_not_gone_back_to_sleep() -> None:
    clock = ManualClock()
    stop = threading.Event()
    go_on = threading.Event()
    ticks: list[float] = []

    def loop() -> None:
        while not stop.is_set():
            ticks.append(clock.now())
            go_on.wait(5.0)  # its work, which the test holds up
            go_on.clear()
            if clock.sleep(stop, 1.0):
                return
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    _until(lambda: ticks == [0.0])
    go_on.set()
    _until(lambda: clock.blocked(thread))
    assert not clock.overdue()
    clock.advance(1.0)
    _until(lambda: len(ticks) == 2)
    assert clock.overdue()  # woke at 1.0, its work not done
    go_on.set()
    _until(lambda: not clock.overdue())
    stop.set()
    thread.join(5.0)
    assert ticks == [0.0, 1.0]
