"""The motors' spool: held off for the arming delay, then as the mode asks (AP_Motors)."""

from __future__ import annotations

from alligatr.sim.arducopter.state import (
    GROUND_IDLE,
    SHUT_DOWN,
    SPOOLING_DOWN,
    SPOOLING_UP,
    THROTTLE_UNLIMITED,
    CopterState,
)

ARMING_DELAY_US = 2_000_000  # config.h ARMING_DELAY_SEC: motors held off after arming


class Motors(CopterState):
    """The spool state, and what a mode asks of it."""

    def _spool_update(self) -> None:
        """The motors' spool state: held off 2 s after arming, then what the mode asks."""
        if not self.armed or self.time_us - self._arm_us < ARMING_DELAY_US:
            self._spool = SHUT_DOWN
            return
        if self._spool in (SPOOLING_UP, SPOOLING_DOWN) and self.time_us >= self._spool_until_us:
            self._spool = THROTTLE_UNLIMITED if self._spool == SPOOLING_UP else GROUND_IDLE
        if self._spool == SHUT_DOWN:
            self._spool = GROUND_IDLE

    def _want_spool(self, unlimited: bool) -> None:
        """The mode's request: THROTTLE_UNLIMITED, or GROUND_IDLE (ground handling)."""
        if self._spool == SHUT_DOWN:
            return
        spool_us = round(self.param("MOT_SPOOL_TIME") * 1e6)
        if unlimited and self._spool in (GROUND_IDLE, SPOOLING_DOWN):
            self._spool, self._spool_until_us = SPOOLING_UP, self.time_us + spool_us
        elif not unlimited and self._spool in (THROTTLE_UNLIMITED, SPOOLING_UP):
            self._spool, self._spool_until_us = SPOOLING_DOWN, self.time_us + spool_us

    def _ground(self) -> None:
        """``make_safe_ground_handling``: motors at ground idle, the copter where it sits."""
        self._want_spool(False)
