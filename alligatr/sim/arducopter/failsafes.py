"""The failsafes: the ground station's (events.cpp), the only one simulated.

RC, battery and EKF failsafes are not reproduced (see the package).
"""

from __future__ import annotations

from alligatr.sim.arducopter.mavlink_numbers import WARNING
from alligatr.sim.arducopter.modes import MODE_INFO, MODES
from alligatr.sim.arducopter.motors import ARMING_DELAY_US
from alligatr.sim.arducopter.state import CopterState

GCS_CHECK_US = 333_333  # failsafe_gcs_check in the 3 Hz loop


class Failsafes(CopterState):
    """The ground-station failsafe: ``failsafe_gcs_check`` and its event."""

    @property
    def failsafe(self) -> bool:
        """A failsafe is on (HEARTBEAT's system_status CRITICAL)."""
        return self.gcs_failsafe

    def heartbeat_from(self, system_id: int) -> None:
        """A HEARTBEAT from ``system_id``: the ground station's counts for its failsafe."""
        if system_id == int(self.param("MAV_GCS_SYSID")):
            self._gcs_seen_us = self.time_us

    def _gcs_failsafe_check(self) -> None:
        action = int(self.param("FS_GCS_ENABLE"))
        if action == 0 or self._gcs_seen_us is None:
            return
        timeout_us = round(self.param("FS_GCS_TIMEOUT") * 1e6)
        late = self.time_us - self._gcs_seen_us > timeout_us
        if not late and self.gcs_failsafe:
            self.gcs_failsafe = False
            self._text(WARNING, "GCS Failsafe Cleared")
        elif late and not self.gcs_failsafe:
            self.gcs_failsafe = True
            self._gcs_failsafe_event(action)

    def _gcs_failsafe_event(self, action: int) -> None:
        options = int(self.param("FS_OPTIONS"))
        info = MODE_INFO[self.mode]
        landing = self.mode == "LAND" or (self.mode == "RTL" and self._rtl_stage == "land")
        if not self.armed:
            self._text(WARNING, "GCS Failsafe")
        elif self._should_disarm_on_failsafe():
            self.disarm(force=True)  # "Disarming motors" first, then the announcement
            self._text(WARNING, "GCS Failsafe - Disarming")
        elif landing and options & 8:
            self._text(WARNING, "GCS Failsafe - Continuing Landing")
        elif options & 16 and not info.autopilot:
            self._text(WARNING, "GCS Failsafe - Continuing Pilot Control")
        else:
            self._text(WARNING, "GCS Failsafe")
            if action == 7:  # Brake, else Land
                if not self.set_mode(MODES["BRAKE"], failsafe=True):
                    self._text(WARNING, "Trying Land Mode")
                    self.set_mode(MODES["LAND"], failsafe=True)
                return
            land = action in (4, 5)
            if land or not self.set_mode(MODES["RTL"], failsafe=True):
                self.set_mode(MODES["LAND"], failsafe=True)

    def _should_disarm_on_failsafe(self) -> bool:
        """``Copter::should_disarm_on_failsafe`` (the pilot's throttle stick is down)."""
        if self.time_us - self._arm_us < ARMING_DELAY_US:
            return True  # in the arming delay
        if MODE_INFO[self.mode].manual_throttle:
            return True  # STABILIZE with the throttle at zero
        return self.land_complete
