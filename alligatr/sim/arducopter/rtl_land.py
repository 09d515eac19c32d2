"""RTL and LAND: the return home, the descent and the disarm once landed.

``ModeRTL`` (mode_rtl.cpp) climbs, returns, loiters and lands; ``ModeLand`` (mode_land.cpp)
descends where it is. The land detector that tells them they are down is in
:mod:`~alligatr.sim.arducopter.land_detector`.
"""

from __future__ import annotations

import math

from alligatr.api import Setpoint
from alligatr.sim.arducopter.state import GROUND_IDLE, CopterState

LAND_PAUSE_US = 4_000_000  # LAND_WITH_DELAY_MS: a failsafe's LAND hovers first
_REACHED_M = 0.1  # an RTL stage is reached within this (wp_nav's radius is larger)
_RTL_ALT_MIN_M = 0.3  # RTL_ALT_MIN, cm 30


class ReturnAndLand(CopterState):
    """RTL's stages (climb, return, loiter, final, land) and LAND's descent."""

    def _start_rtl(self) -> None:
        d = self.drone
        x, y, z = d.position
        hx, hy = self.home if self.home is not None else (x, y)
        climb_min = max(self.param("RTL_CLIMB_MIN"), 0.0) / 100.0
        min_alt = max(_RTL_ALT_MIN_M, z + climb_min)
        target = max(self.param("RTL_ALT") / 100.0, min_alt)
        slope = self.param("RTL_CONE_SLOPE")
        if slope >= 0.5:
            target = min(target, max(math.hypot(hx - x, hy - y) * slope, min_alt))
        if self._fence_enabled() and int(self.param("FENCE_TYPE")) & 1:
            target = min(target, self.param("FENCE_ALT_MAX") - self.param("FENCE_MARGIN"))
        self._rtl_alt_m = max(target, z)  # never lower on the way home
        self._rtl_stage = "climb"
        if d.airborne:
            d.hold()  # the climb starts from the stopping point
            sp = d.setpoint
            d.command(Setpoint(sp.x_m, sp.y_m, self._rtl_alt_m))

    def _rtl_run(self) -> None:
        d = self.drone
        x, y, z = d.position
        sp = d.setpoint
        reached = math.hypot(sp.x_m - x, sp.y_m - y) < _REACHED_M and abs(sp.z_m - z) < _REACHED_M
        hx, hy = self.home if self.home is not None else (x, y)
        if self._rtl_stage == "climb" and reached:
            self._rtl_stage = "return"
            speed = self.param("RTL_SPEED") or self.param("WPNAV_SPEED")
            d.command(Setpoint(hx, hy, self._rtl_alt_m, speed_mps=speed / 100.0))
        elif self._rtl_stage == "return" and reached:
            self._rtl_stage = "loiter"
            self._loiter_until_us = self.time_us + round(self.param("RTL_LOIT_TIME") * 1000.0)
        elif self._rtl_stage == "loiter" and self.time_us >= self._loiter_until_us:
            final_m = self.param("RTL_ALT_FINAL") / 100.0
            if final_m > 0.0:
                self._rtl_stage = "final"
                d.command(Setpoint(hx, hy, final_m))
            else:
                self._rtl_stage = "land"
                self._start_land(hx, hy)

    def _start_land(self, x_m: float, y_m: float, pause: bool = False) -> None:
        self._land_xy = (x_m, y_m)
        self._land_speed_mps = 0.0
        self._land_after_us = self.time_us + (LAND_PAUSE_US if pause else 0)
        if pause and self.drone.airborne:
            self.drone.hold()

    def _land_run(self) -> None:
        if self.land_complete:
            self._ground()
            if self._spool == GROUND_IDLE:
                self.disarm(force=True)  # landed at ground idle: LAND disarms
            return
        if self.time_us < self._land_after_us:
            return
        self._want_spool(True)
        d = self.drone
        if d.position[2] > self.param("LAND_ALT_LOW") / 100.0:
            speed = max(abs(self.param("LAND_SPEED_HIGH") or self.param("WPNAV_SPEED_DN")),
                        abs(self.param("LAND_SPEED")))  # never slower than LAND_SPEED
        else:
            speed = self.param("LAND_SPEED")
        speed_mps = abs(speed) / 100.0
        if speed_mps != self._land_speed_mps and speed_mps > 0.0:
            self._land_speed_mps = speed_mps
            d.command(Setpoint(self._land_xy[0], self._land_xy[1], 0.0, speed_mps=speed_mps))
