"""The setpoint stream, the planner's watchdog, and the hand-overs of the mode.

- **Setpoints** are SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, position only
  (type mask ``0b110111111000``) or position and yaw (``0b100111111000``), streamed at
  ``setpoint_rate`` (2 to 20 Hz) between the planner's ticks. A setpoint's speed limit is not
  sent (ArduCopter flies GUIDED targets at WPNAV_SPEED). Nothing goes out while the mission
  does not have the copter, the link is lost, or the position is older than
  ``telemetry_timeout``.
- **The watchdog.** A planner silent for ``planner_timeout`` while it has the copter has
  stopped: the copter is left in the mission's ``operator.on_crash`` mode, and
  :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.cause` says the watchdog took it (until
  GUIDED and :meth:`Setpoints.resume` give it back).
- **Hand-overs.** The operator's abort and manual, the run's end and its crash hand the copter
  to a mode of the mission's ``operator`` section, one at a time, confirmed by a heartbeat in
  that mode. Setpoints and hand-overs send under one mode's lock, so no setpoint can follow a
  mode command onto the link and land in the new mode.
- **On a crash.** A run that ends on an error, Ctrl-C or a signal while the copter is still in
  GUIDED leaves it in ``operator.on_crash`` (LOITER by default; RTL or LAND): ArduCopter never
  times out a GUIDED target, so a companion computer that stops would leave it hovering until
  its battery failsafe (:meth:`Setpoints.emergency`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from typing import Any

from pymavlink import mavutil

from alligatr.api import Setpoint
from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.geometry import FieldFrame
from alligatr.vehicles.mavlink.control import GUIDED, Control
from alligatr.vehicles.mavlink.launch import Launch
from alligatr.vehicles.mavlink.link import MODE_NUMBERS

__all__ = ["POSITION_AND_YAW", "POSITION_ONLY", "Setpoints"]

_MAV = mavutil.mavlink

POSITION_ONLY = 0b110111111000
"""SET_POSITION_TARGET_LOCAL_NED's type mask for a position: velocity, acceleration, yaw and
yaw rate ignored."""

POSITION_AND_YAW = 0b100111111000
"""The type mask for a position and a yaw."""


class Setpoints(Launch):
    """The setpoints, the watchdog and the hand-overs, over :class:`Launch` (see the module)."""

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        super().__init__(params, clock=clock)
        self.setpoint_rate_hz = float(params.get("setpoint_rate", 10.0))
        self.planner_timeout_s = float(params.get("planner_timeout", 2.0))
        self.telemetry_timeout_s = float(params.get("telemetry_timeout", 1.0))
        # The mission's operator modes (set by connect): on a crash, abort and manual.
        self.on_crash = "LOITER"
        self.abort_mode = "RTL"
        self.manual_mode = "LOITER"
        self.frame: FieldFrame | None = None  # placed by connect
        self._mode_lock = threading.Lock()  # one hand-over of the mode at a time
        # The setpoint stream (under _lock): the latest SET_POSITION_TARGET_LOCAL_NED's
        # arguments, when the planner last gave one and when commanding was last refused.
        self._stream: tuple[Any, ...] | None = None
        self._setpoint_wall: float | None = None
        self._held_back_wall = -math.inf
        self._refused = False

    def _may_command(self) -> str:
        """Why no setpoint may go out now, or "" (call under the lock)."""
        self._check_link()
        c = self._control
        if self._conn is None or c.closed:
            return "the vehicle is closed"
        if c.failure:
            return c.failure
        if c.link_lost_since is not None:
            return "the link is lost"
        position = self._latest.get("LOCAL_POSITION_NED")
        if position is None or position[1] < c.fresh_after:
            return "waiting for a fresh position"
        if self._clock.now() - position[1] > self.telemetry_timeout_s:
            return f"the position estimate is older than {self.telemetry_timeout_s:g} s"
        if c.handed_to:
            return f"the copter was handed to {c.handed_to}"
        if self._mode != GUIDED:
            return f"the copter is in {self._mode}, not GUIDED"
        if c.taken:
            return "the copter is back in GUIDED, but not resumed"
        if not self._armed:
            return "the copter is disarmed"
        if c.control is Control.TAKING_OFF:
            return f"the take-off is climbing ({self._takeoff_state()})"
        return ""

    def command(self, setpoint: Setpoint) -> None:
        """Send ``setpoint`` as a LOCAL_NED position target, unless commanding is not allowed.

        Nothing goes out while the pilot has the vehicle, the link is lost, the estimate is
        stale, or no position has come since the link returned; the first refusal of a run of
        them is an event. The setpoint is then streamed at ``setpoint_rate`` until the next.
        None goes out while a hand-over of the mode is under way, so none can follow the mode
        command onto the link and land in the new mode.
        """
        if not self._mode_lock.acquire(blocking=False):
            return
        try:
            self._command_locked(setpoint)
        finally:
            self._mode_lock.release()

    def _command_locked(self, setpoint: Setpoint) -> None:
        with self._lock:
            if not self._may_send():
                return
            assert self.frame is not None
            north, east, down = self.frame.to_ned(setpoint.x_m, setpoint.y_m, setpoint.z_m)
            yaw = setpoint.yaw_rad
            with_yaw = yaw is not None and math.isfinite(yaw)
            self._stream = (_MAV.MAV_FRAME_LOCAL_NED,
                            POSITION_AND_YAW if with_yaw else POSITION_ONLY, north, east, down,
                            0, 0, 0, 0, 0, 0,
                            self.frame.yaw_to_ned(yaw) if with_yaw and yaw is not None
                            else 0.0, 0)
            self._setpoint_wall = self._clock.now()
            message = self._setpoint_message()
        if message is not None:
            self._send("set_position_target_local_ned_send", *message)

    def _may_send(self) -> bool:
        """Whether a setpoint may go out now; the first refusal of a run is an event (lock)."""
        why = self._may_command()
        if why:
            # Never re-send a target from before: the pilot may have flown elsewhere.
            self._stream = None
            self._held_back_wall = self._clock.now()
            if not self._refused:
                self._refused = True
                self._events.append(f"setpoint not sent: {why}")
            return False
        self._refused = False
        return True

    def _setpoint_message(self) -> tuple[Any, ...] | None:
        """The latest setpoint's SET_POSITION_TARGET_LOCAL_NED arguments (under the lock)."""
        if self._stream is None:
            return None
        boot_ms = 0 if self._boot_s is None else int(self._boot_s * 1000.0)
        return (boot_ms & 0xFFFFFFFF, *self._target, *self._stream)

    def _setpoint_loop(self) -> None:
        """Stream the latest setpoint at ``setpoint_rate``; the planner's watchdog.

        A planner that has given no setpoint for ``planner_timeout`` while it may command
        (the time held back by a takeover, a lost link or a stale estimate does not count)
        has stopped: the copter goes to ``on_crash`` rather than hover on a dead target.
        """
        period = 1.0 / self.setpoint_rate_hz
        due = self._clock.now() + period
        # On a fixed schedule, so the stream keeps its rate however long each send takes;
        # a loop that fell more than a period behind starts again rather than bursting.
        while not self._clock.sleep(self._stop, due - self._clock.now()):
            due += period
            if self._clock.now() > due:
                due = self._clock.now() + period
            # The check and the send under the mode's lock: no copy can follow a hand-over's
            # mode command onto the link.
            if not self._mode_lock.acquire(blocking=False):
                continue  # a hand-over of the mode under way
            try:
                with self._lock:
                    if (self._setpoint_wall is None or self._control.closed
                            or not self._may_send()):
                        continue  # nothing to stream yet, or not allowed now
                    silent = self._clock.now() - max(self._setpoint_wall, self._held_back_wall)
                    stalled = silent > self.planner_timeout_s
                    message = None if stalled else self._setpoint_message()
                if message is not None:
                    self._send("set_position_target_local_ned_send", *message)
            finally:
                self._mode_lock.release()
            if stalled and self._hand_over(self.on_crash, f"no setpoint from the planner for "
                                           f"{silent:.1f} s", retries=0, wait=False) == "":
                # For cause(): the summary of a run that ends so says it.
                self._control.note_watchdog(f"the watchdog left the copter in {self.on_crash} "
                                            f"(no setpoint from the planner for {silent:.1f} s)")

    def resume(self) -> bool:
        """After a takeover: take the vehicle back, if the pilot has put it in GUIDED.

        Returns:
            Whether commanding resumed (False while the mode is anything but GUIDED).
        """
        with self._lock:
            if self._mode != GUIDED:
                return False
            if self._control.resume():
                self._events.append("resumed in GUIDED")
            return True

    def emergency(self, why: str) -> bool:
        """The run is ending on an error or a signal: leave the copter in ``on_crash``.

        Only while this computer still has it (armed, in GUIDED, not taken over, link up): a
        pilot who has taken over keeps the mode they chose. One try, its acknowledgement
        awaited; never raises.

        Returns:
            Whether the autopilot accepted the mode.
        """
        return self._hand_over(self.on_crash, why, retries=0) == ""

    def finish(self) -> str:
        """The run is over: if this computer still has the copter, leave it in ``on_crash``.

        A mission's end over the pad, or a run out of time: nobody will command the copter
        any more, and ArduCopter would hold the last GUIDED target until its battery
        failsafe. LOITER holds the same point and answers the pilot's sticks.
        """
        return self._hand_over(self.on_crash, "the run is over", retries=0)

    def abort(self) -> str:
        """The operator's abort: hand the copter to the mission's abort mode (RTL or LAND).

        Returns:
            "" once the autopilot has it, else why not (the pilot has it, a refusal).
        """
        return self._hand_over(self.abort_mode, "abort")

    def release(self) -> str:
        """The operator's manual: hand the copter to the pilot in the mission's manual mode.

        Until the pilot puts it back in GUIDED and :meth:`resume` is called, nothing is sent.

        Returns:
            "" once the autopilot is in that mode, else why not.
        """
        return self._hand_over(self.manual_mode, "manual")

    def _hand_over(self, mode: str, why: str, *, retries: int | None = None,
                   wait: bool = True) -> str:
        """Switch the autopilot to ``mode`` and stop commanding; "" or why it did not.

        Only while this computer has the copter: armed, in GUIDED, not taken over, the link
        up (from the launch's GUIDED on: a Ctrl-C during the take-off counts). One hand-over
        at a time (``wait=False``: none if one is under way); the change is confirmed by a
        heartbeat in ``mode``, as the launch's GUIDED is.
        """
        if not self._mode_lock.acquire(timeout=3.0 * self.command_timeout_s if wait else 0.0):
            return "a hand-over is under way"
        try:
            c = self._control
            with self._lock:
                if c.closed:
                    return "the vehicle is closed"
                if c.link_lost_since is not None:
                    if self._armed and self._mode == GUIDED and not c.taken:
                        self._events.append(f"{why}: could not leave it in {mode}: the link is "
                                            "lost (it holds its last target until the pilot "
                                            "or its failsafes act)")
                    return "the link is lost"
                if not self._armed:
                    return "the copter is not armed"
                if self._mode != GUIDED or c.taken:
                    return f"the copter is in {self._mode}: not ours to hand over"
                # A heartbeat in the new mode may come before the acknowledgement, or after
                # its last try: it is this computer's change, not the pilot's.
                c.begin_hand_over(mode)
            try:
                self._command(_MAV.MAV_CMD_DO_SET_MODE, f"mode {mode}",
                              _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_NUMBERS[mode],
                              retries=retries)
            except VehicleError as exc:
                with self._lock:
                    if not c.taken:  # no heartbeat showed the change either
                        self._events.append(f"{why}: could not leave it in {mode} ({exc}): "
                                            f"it is in {self._mode}")
                return str(exc)
            c.hand_over(mode)  # nothing more goes out: the copter is in mode's hands
            try:
                self._wait(lambda: self._mode == mode, self.command_timeout_s, "")
                shown = ""
            except VehicleError:  # acknowledged: its heartbeat is late, or lost
                shown = f" (acknowledged; its heartbeats still show {self._mode})"
            with self._lock:
                self._events.append(f"{why}: left in {mode}{shown}")
            return ""
        finally:
            with self._lock:
                # A heartbeat of the change may still be on its way: ours for a while yet.
                self._control.end_hand_over(self._clock.now() + 2.0 * self.command_timeout_s)
                self._held_back_wall = self._clock.now()  # the planner was held back meanwhile
            self._mode_lock.release()
