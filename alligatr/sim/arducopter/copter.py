"""ArduCopter: its parts put together, and its step, in the order of ArduCopter's loop."""

from __future__ import annotations

from alligatr.sim.arducopter.arming import PREARM_PERIOD_US, Arming
from alligatr.sim.arducopter.failsafes import GCS_CHECK_US, Failsafes
from alligatr.sim.arducopter.fence import Fence
from alligatr.sim.arducopter.guided import Guided
from alligatr.sim.arducopter.land_detector import LandDetector
from alligatr.sim.arducopter.mavlink_numbers import IN_AIR, LANDING, ON_GROUND, TAKEOFF
from alligatr.sim.arducopter.modes import Modes
from alligatr.sim.arducopter.motors import Motors
from alligatr.sim.arducopter.rtl_land import ReturnAndLand
from alligatr.sim.arducopter.startup import StartUp
from alligatr.sim.arducopter.state import CURRENT_ARMED_A, CURRENT_FLYING_A, CURRENT_IDLE_A


class ArduCopter(StartUp, Arming, Motors, Modes, Guided, ReturnAndLand, LandDetector,
                 Failsafes, Fence):
    """ArduCopter's logic flying ``drone``; see :mod:`alligatr.sim.arducopter`.

    Args:
        drone: The physics: its position controller flies what this logic decides.
        params: The parameter table (read live: a PARAM_SET takes effect at once).
        ekf_ready_s: When the EKF uses GPS (positions from then; its origin at half of it).
        imu_settle_s: When the gyros are consistent (the accelerometers at half of it).
        start_up_s: When its start-up ends (``ap.initialised``; 0, already over): until then
            its heartbeat says BOOT and arming is refused; then it says "ArduPilot Ready"
            and sets STABILIZE again.
    """

    @property
    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE's MAV_LANDED_STATE (``GCS_MAVLINK_Copter::landed_state``)."""
        if self.land_complete:
            return ON_GROUND
        if self.mode == "LAND" or (self.mode == "RTL" and self._rtl_stage == "land"):
            return LANDING
        if self.mode == "GUIDED" and self._submode == "takeoff" and not self._takeoff_complete:
            return TAKEOFF
        return IN_AIR

    # -- time -------------------------------------------------------------------------------

    def step(self, dt_us: int) -> None:
        """Advance by ``dt_us`` microseconds: the physics, then ArduCopter's loops."""
        self.time_us += dt_us
        dt_s = dt_us / 1e6
        self.drone.step(dt_s)
        self._boot()
        self._spool_update()
        if self._falling:
            if not self.drone.airborne:
                self._falling = False
                if not self.armed:  # (re-armed on the way down: the motors stay on)
                    self.drone.disarm()
        elif self.armed:
            self._run_mode()
        self._land_detector(dt_us)
        self._auto_disarm()
        if self.armed:
            self._fence_check()
        if self.time_us >= self._gcs_next_us:
            self._gcs_next_us = self.time_us + GCS_CHECK_US
            self._gcs_failsafe_check()
        if self.time_us >= self._prearm_next_us:
            self._prearm_next_us = self.time_us + PREARM_PERIOD_US
            self._prearm_update()
        flying = self.armed and self.drone.airborne
        self.current_a = (CURRENT_FLYING_A if flying else CURRENT_ARMED_A if self.armed
                          else CURRENT_IDLE_A)
        self.consumed_mah += self.current_a * dt_s / 3.6

