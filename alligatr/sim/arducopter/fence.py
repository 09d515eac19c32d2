"""The fence: a ceiling and a circle about home (AC_Fence, fence.cpp).

Its breaches are told and acted on while armed (RTL, LAND or BRAKE); a destination outside
it is dropped (GUIDED) and an arming outside it refused (the pre-arm checks).
"""

from __future__ import annotations

import math

from alligatr.sim.arducopter.mavlink_numbers import INFO, NOTICE
from alligatr.sim.arducopter.modes import MODES
from alligatr.sim.arducopter.state import CopterState

FENCE_RECOVERY_US = 10_000_000  # a mode change ignores new breaches for 10 s
FENCE_GIVE_UP_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE


class Fence(CopterState):
    """The fence's checks and, on a new breach, its action (``Copter::fence_check``)."""

    def _manual_recovery_start(self) -> None:
        """A mode change while a fence is breached: new breaches are ignored for 10 s."""
        if self.param("FENCE_ACTION") != 0.0 and self._fence_breaches:
            # AC_Fence::manual_recovery_start: only while a fence is breached
            self._recovery_until_us = self.time_us + FENCE_RECOVERY_US
            self._text(INFO, "Manual recovery started")

    def _fence_enabled(self) -> bool:
        return self.param("FENCE_ENABLE") != 0.0

    def _within_fence(self, x: float, y: float, z: float) -> bool:
        kind = int(self.param("FENCE_TYPE"))
        hx, hy = self.home if self.home is not None else (0.0, 0.0)
        if kind & 1 and z > self.param("FENCE_ALT_MAX"):
            return False
        return not (kind & 2 and math.hypot(x - hx, y - hy) > self.param("FENCE_RADIUS"))

    def _breaches(self) -> int:
        """The fences breached now: bit 1 the ceiling, bit 2 the circle (FENCE_TYPE's bits)."""
        if not self._fence_enabled() or self.home is None:
            return 0
        kind = int(self.param("FENCE_TYPE"))
        x, y, z = self.drone.position
        breaches = 0
        if kind & 1 and z >= self.param("FENCE_ALT_MAX"):
            breaches |= 1
        if kind & 2 and math.hypot(x - self.home[0], y - self.home[1]) >= self.param(
                "FENCE_RADIUS"):
            breaches |= 2
        return breaches

    def _fence_check(self) -> None:
        breaches = self._breaches()
        new = breaches & ~self._fence_breaches
        cleared = self._fence_breaches and not breaches
        self._fence_breaches = breaches
        if cleared and not self.land_complete:
            self._text(NOTICE, "Fence breach cleared")
        if not new or self.time_us < self._recovery_until_us:
            return
        if not self.land_complete:
            self._text(NOTICE, f"{fence_names(new)} breached")
        action = int(self.param("FENCE_ACTION"))
        if action == 0:
            return
        if self.land_complete:
            self.disarm(force=True)
            return
        x, y, z = self.drone.position
        hx, hy = self.home if self.home is not None else (x, y)
        beyond = max(z - self.param("FENCE_ALT_MAX") if new & 1 else 0.0,
                     math.hypot(x - hx, y - hy) - self.param("FENCE_RADIUS") if new & 2
                     else 0.0)
        if beyond > FENCE_GIVE_UP_M or action == 2:
            self.set_mode(MODES["LAND"])
        elif action == 4:
            if not self.set_mode(MODES["BRAKE"]):
                self.set_mode(MODES["LAND"])
        elif not self.set_mode(MODES["RTL"]):
            self.set_mode(MODES["LAND"])


def fence_names(breaches: int) -> str:
    """The breached fences' names, as ArduCopter's texts have them (``Max Alt and Circle``)."""
    names = [name for bit, name in ((1, "Max Alt"), (2, "Circle")) if breaches & bit]
    return " and ".join(names)
