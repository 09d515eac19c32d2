"""The land detector and the auto-disarm it drives (land_detector.cpp, motors.cpp)."""

from __future__ import annotations

from alligatr.sim.arducopter.state import GROUND_IDLE, CopterState

LAND_DETECTOR_US = 1_000_000  # LAND_DETECTOR_TRIGGER_SEC


class LandDetector(CopterState):
    """``land_complete`` once on the ground for 1 s; the disarm after ``DISARM_DELAY``."""

    def _land_detector(self, dt_us: int) -> None:
        if not self.armed:
            self.land_complete, self._ground_us = True, 0
            return
        if self.land_complete:
            return
        if not self.drone.airborne and abs(self.drone.velocity[2]) < 1.0:
            self._ground_us += dt_us
            if self._ground_us >= LAND_DETECTOR_US:
                self.land_complete = True
        else:
            self._ground_us = 0

    def _auto_disarm(self) -> None:
        delay_us = round(min(max(self.param("DISARM_DELAY"), 0.0), 127.0)) * 1_000_000
        if not self.armed or delay_us == 0 or self._spool > GROUND_IDLE or not self.land_complete:
            self._disarm_begin_us = self.time_us
            return
        if self.time_us - self._disarm_begin_us >= delay_us:
            self.disarm(force=True)
            self._disarm_begin_us = self.time_us
