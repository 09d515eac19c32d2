"""Simulated autopilots for the MAVLink vehicle's tests, and a lockstep of their clocks.

:class:`Recording` is a :class:`~alligatr.sim.autopilot.SimAutopilot` on a loopback TCP port
that notes every position target it receives, with its mode and landed state then, and the
time of every time-stamped message it sends. :class:`Lockstep` steps one from the test thread
and moves a :class:`~alligatr.clock.ManualClock`, the vehicle's, with it: every timeout the
vehicle measures is then measured in the test's time, however loaded the machine.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from alligatr.clock import ManualClock
from alligatr.sim.autopilot import SimAutopilot
from alligatr.vehicles.mavlink import MavlinkVehicle

#: Messages whose ``time_boot_ms`` tells how far the vehicle has read.
_STAMPED = {30, 32, 33}  # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT


class Recording:
    """An autopilot that notes every position target it receives, with its mode then.

    Attributes:
        targets: (simulated time, mode) of each position target, in order.
        landed: the autopilot's landed state (MAV_LANDED_STATE) at each target.
        stamped_ms: the ``time_boot_ms`` of the newest time-stamped message it sent.
        commands: (simulated time, command, param1) of every COMMAND_LONG it handled.
    """

    def __init__(self, **options: Any) -> None:
        # At 30x, ArduCopter's 10 s auto-disarm on the ground is a third of a wall second: a
        # loaded machine could lose the take-off to it. The tests that need it set it.
        params = {"DISARM_DELAY": 0.0, **options.pop("params", {})}
        options.setdefault("ekf_ready_s", 1.0)
        options.setdefault("imu_settle_s", 0.5)
        self.ap = SimAutopilot("tcpin:127.0.0.1:0", params=params, **options)
        self.targets: list[tuple[float, str]] = []
        self.landed: list[int] = []
        self.commands: list[tuple[float, int, float]] = []
        self.stamped_ms = -1
        handle, send, command = (self.ap._handle_position_target, self.ap._send_message,
                                 self.ap._handle_command)

        def noting(msg: Any) -> None:
            self.targets.append((self.ap.time_s, self.ap.mode))
            self.landed.append(self.ap.copter.landed_state)
            handle(msg)

        def sending(message_id: int) -> None:
            send(message_id)
            if message_id in _STAMPED:
                self.stamped_ms = self.ap.time_boot_ms

        def commanded(msg: Any, is_int: bool) -> None:
            self.commands.append((self.ap.time_s, int(msg.command), float(msg.param1)))
            command(msg, is_int)
        self.ap._handle_position_target = noting  # type: ignore[method-assign]
        self.ap._send_message = sending  # type: ignore[method-assign]
        self.ap._handle_command = commanded  # type: ignore[method-assign]

    @property
    def url(self) -> str:
        return f"tcp:127.0.0.1:{self.ap.port}"

    def commanded(self, command: int) -> list[tuple[float, float]]:
        """(simulated time, param1) of each ``command`` the autopilot handled."""
        return [(t, p1) for t, c, p1 in self.commands if c == command]


def wait_for(condition: Callable[[], object], timeout_s: float = 10.0) -> None:
    """Wait (real time) until ``condition()``: only for what a thread will surely do soon."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


class Lockstep:
    """A :class:`Recording` stepped from the test thread, the vehicle's clock moved with it.

    Each step advances the autopilot by :attr:`DT` of simulated time and the vehicle's
    :class:`ManualClock` by the same, then waits (real time, bounded) until the vehicle has
    read what the step sent. Calls that block the vehicle's caller (``connect``,
    ``launch``) run in a thread (:meth:`call`) while the test steps.
    """

    DT = 0.02

    def __init__(self, rec: Recording, vehicle: MavlinkVehicle, clock: ManualClock) -> None:
        self.rec, self.ap, self.vehicle, self.clock = rec, rec.ap, vehicle, clock
        self.silent = False  # the autopilot steps, but nothing it sends reaches the vehicle

    def step(self, seconds: float = DT) -> None:
        for _ in range(max(1, round(seconds / self.DT))):
            if not self.silent:
                self.ap.step(self.DT)
            self.clock.advance(self.DT)
            self.settle()

    def settle(self) -> None:
        """Wait until the vehicle has read the newest time-stamped message sent, and its
        periodic loops (the heartbeat, the setpoint stream) have done what was due."""
        sent = self.rec.stamped_ms
        # Before the vehicle has heard any (its link not up yet), there is nothing to catch up.
        if sent >= 0 and not self.silent and self.vehicle._boot_s is not None:
            wait_for(lambda: (self.vehicle._boot_s or -1.0) * 1000.0 >= sent - 0.5)
        else:
            time.sleep(0.0005)  # nothing to read: give the vehicle's threads a moment
        wait_for(lambda: not self.clock.overdue())

    def until(self, condition: Callable[[], object], max_s: float) -> float:
        """Step until ``condition()``; the simulated seconds it took (fails after ``max_s``)."""
        start = self.ap.time_s
        while not condition():
            assert self.ap.time_s - start < max_s, f"not within {max_s} s of simulated time"
            self.step()
        return self.ap.time_s - start

    def _waits(self, thread: threading.Thread, patience_s: float = 2.0) -> bool:
        """Wait (real time) until ``thread`` waits on the clock or ends; False if it ended.

        After ``patience_s`` of real time running (it waits on something else), True anyway.
        """
        deadline = time.monotonic() + patience_s
        while thread.is_alive() and not self.clock.blocked(thread):
            if time.monotonic() > deadline:
                return True
            time.sleep(0.0002)
        return thread.is_alive()

    def call(self, function: Callable[[], object], max_s: float) -> Any:
        """Run ``function`` in a thread, stepping until it returns; its result (or raise)."""
        box: dict[str, Any] = {}

        def run() -> None:
            try:
                box["result"] = function()
            except BaseException as exc:  # handed to the test thread
                box["error"] = exc
        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        start = self.ap.time_s
        while thread.is_alive():
            assert self.ap.time_s - start < max_s, f"not within {max_s} s of simulated time"
            # Time moves only while the call waits on the clock (for an acknowledgement, a
            # heartbeat): a thread the machine has not scheduled yet must not lose its time.
            if not self._waits(thread):
                continue
            self.step()
        thread.join()
        if "error" in box:
            raise box["error"]
        return box.get("result")
