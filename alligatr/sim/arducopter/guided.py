"""GUIDED: the take-off (NAV_TAKEOFF) and position targets (mode_guided.cpp, takeoff.cpp)."""

from __future__ import annotations

import math

from alligatr.api import Setpoint
from alligatr.sim.arducopter.mavlink_numbers import ACCEPTED, FAILED
from alligatr.sim.arducopter.modes import MODE_INFO
from alligatr.sim.arducopter.state import THROTTLE_UNLIMITED, CopterState

TAKEOFF_LIFT_US = 300_000  # throttle ramp until the climb is detected (SITL: about 0.3 s)
TAKEOFF_DONE_M = 0.03  # auto_takeoff's stop distance with the default limits


class Guided(CopterState):
    """GUIDED's sub-modes: the take-off, a position target, and holding (``velaccel``)."""

    def takeoff(self, altitude_m: float, pilot_may_navigate: bool = False) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home (``Mode::do_user_takeoff``)."""
        allowed = MODE_INFO[self.mode].user_takeoff
        if (not self.armed or not self.land_complete or allowed == "never"
                or (allowed == "pilot" and not pilot_may_navigate)
                or not math.isfinite(altitude_m) or altitude_m <= self.drone.position[2]):
            return FAILED
        self.auto_armed = True
        if self.mode == "GUIDED":
            self._submode = "takeoff"
            self._takeoff_alt_m = altitude_m
            self._takeoff_complete = False
            self._lift_us = None
        # In LOITER, POSHOLD and ALT_HOLD the pilot's stick shapes the climb; it is down here,
        # so the take-off is accepted and the copter does not climb (as in a default SITL).
        return ACCEPTED

    def _takeoff_run(self) -> None:
        if not self.armed or not self.auto_armed:
            self._ground()
            return
        self._want_spool(True)
        if self._spool != THROTTLE_UNLIMITED:
            return  # the arming delay, or spooling up
        d = self.drone
        if self.land_complete:
            if self._lift_us is None:
                self._lift_us = self.time_us + TAKEOFF_LIFT_US
            if self.time_us >= self._lift_us:
                self.land_complete = False
                self._ground_us = 0
                x, y, _ = d.position
                d.command(Setpoint(x, y, self._takeoff_alt_m,
                                   speed_mps=self.param("WPNAV_SPEED_UP") / 100.0))
            return
        if (not self._takeoff_complete and abs(d.position[2] - self._takeoff_alt_m)
                <= TAKEOFF_DONE_M and abs(d.velocity[2]) < 0.25):
            self._takeoff_complete = True

    def position_target(self, north_m: float, east_m: float, down_m: float,
                        yaw_ned_rad: float | None, *, offset: bool = False) -> None:
        """A GUIDED position target in LOCAL_NED (``offset``: from the copter), with a yaw."""
        if self.mode != "GUIDED":
            return
        d = self.drone
        if offset:
            x0, y0, z0 = d.position
            north_m, east_m, down_m = north_m + y0, east_m + x0, down_m - z0
        if not all(math.isfinite(v) for v in (north_m, east_m, down_m)):
            return
        if self._fence_enabled() and not self._within_fence(east_m, north_m, -down_m):
            return  # check_destination_within_fence: dropped, the sub-mode goes on
        yaw = None
        if yaw_ned_rad is not None and math.isfinite(yaw_ned_rad):
            yaw = math.remainder(math.pi / 2.0 - yaw_ned_rad, 2.0 * math.pi)
        self._submode = "pos"  # pos_control_start: the take-off, if any, is abandoned
        self._target = Setpoint(east_m, north_m, -down_m, yaw,
                                self.param("WPNAV_SPEED") / 100.0)
        if not self._disarmed_or_landed() and not self._falling:
            d.command(self._target)

    def stop_target(self) -> None:
        """A target GUIDED cannot take (a frame or mask it rejects): ``init(true)``, stop."""
        if self.mode != "GUIDED":
            return
        self._submode, self._target = "velaccel", None
        if self.drone.airborne and not self._falling:
            self.drone.hold()
