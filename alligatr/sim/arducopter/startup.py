"""ArduCopter's start-up: ``ap.initialised``, the EKF's origin and home, its use of GPS.

The timings are the constructor's (``start_up_s``, ``ekf_ready_s``); the IMUs' consistency,
which the pre-arm checks read, is in :mod:`~alligatr.sim.arducopter.arming`.
"""

from __future__ import annotations

from alligatr.sim.arducopter.mavlink_numbers import INFO
from alligatr.sim.arducopter.state import CopterState


class StartUp(CopterState):
    """``Copter::init_ardupilot``'s end and the EKF's progress, as time passes."""

    def _boot(self) -> None:
        if not self.initialised and self.time_us >= self._initialised_us:
            # Copter::init_ardupilot's end: INITIAL_MODE (STABILIZE) is set again, whatever a
            # ground station set meanwhile, without a text.
            self.initialised = True
            if self.mode != "STABILIZE":
                self.mode = "STABILIZE"
                self.heartbeat_due = True
            self._text(INFO, "ArduPilot Ready")
        if not self.origin_set and self.time_us >= self._origin_us:
            self.origin_set = True
            x, y, _ = self.drone.position
            self.home = (x, y)
            self._text(INFO, "EKF3 IMU0 origin set")
        if not self.ekf_ready and self.time_us >= self._gps_us:
            self.ekf_ready = True
            self._text(INFO, "EKF3 IMU0 is using GPS")
