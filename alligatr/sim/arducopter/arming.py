"""The pre-arm checks, arming and disarming (AP_Arming, AP_Arming_Copter).

The checks run at 1 Hz while disarmed; their failures are told as ``PreArm: ...`` texts now
and then, and an arming refused tells its own as ``Arm: ...`` texts.
"""

from __future__ import annotations

from alligatr.api import Setpoint
from alligatr.sim.arducopter.fence import fence_names
from alligatr.sim.arducopter.mavlink_numbers import (
    ACCEPTED,
    CRITICAL,
    FAILED,
    INFO,
    TEMPORARILY_REJECTED,
    WARNING,
)
from alligatr.sim.arducopter.modes import MODE_INFO
from alligatr.sim.arducopter.state import SHUT_DOWN, CopterState

PREARM_PERIOD_US = 1_000_000  # AP_Arming::update at 1 Hz
PREARM_DISPLAY_US = 30_000_000  # PREARM_DISPLAY_PERIOD
PREARM_AGAIN_US = 4_000_000  # a check that newly fails is told after 4 s


class Arming(CopterState):
    """The pre-arm checks, ``AP_Arming::update``, arming and disarming."""

    @property
    def arming_checks(self) -> bool:
        """ARMING_CHECK is not 0: SYS_STATUS's pre-arm bit is enabled."""
        return self.param("ARMING_CHECK") != 0.0

    def prearm_failures(self) -> list[str]:
        """The pre-arm checks that fail now, as ArduCopter words them (without the prefix)."""
        if not self.arming_checks:
            return self._mandatory_failures()  # ARMING_CHECK 0: only the mandatory checks
        t = self.time_us
        failures: list[str] = []
        if self.gcs_failsafe:
            failures.append("GCS failsafe on")
        if t < self._accels_us:
            failures.append("Accels inconsistent")
        elif t < self._gyros_us:
            failures.append("Gyros inconsistent")
        if t < self._ekf_active_us:
            failures.append("EKF attitude is bad")
        # AP_Arming_Copter::gps_checks: AP_Arming's GPS checks first, only when the mode or a
        # circle fence needs a position; then the mandatory ones.
        if (self._mode_requires_gps() or self._fence_requires_gps()) and not self.origin_set:
            failures.append("AHRS: waiting for home")
        else:
            failures.extend(self._mandatory_failures())
        if self.ekf_ready:
            breach = self._breaches()
            if breach:
                failures.append(f"Vehicle breaching {fence_names(breach)}")
        return failures

    def _mandatory_failures(self) -> list[str]:
        """``mandatory_gps_checks``: run even with ARMING_CHECK 0 or a forced arming."""
        if self.time_us < self._ekf_active_us:
            return ["AHRS: not using configured AHRS type"]
        if self._mode_requires_gps():
            return [] if self.ekf_ready else ["Need Position Estimate"]
        if self._fence_requires_gps() and not self.ekf_ready:
            return ["Fence enabled, need position estimate"]
        return []

    def _mode_requires_gps(self) -> bool:
        return MODE_INFO[self.mode].requires_gps

    def _fence_requires_gps(self) -> bool:
        """A circle (or polygon) fence is enabled: it needs a position."""
        return self._fence_enabled() and int(self.param("FENCE_TYPE")) & 6 != 0

    def _prearm_update(self) -> None:
        """``AP_Arming::update``: the checks at 1 Hz; their failures shown now and then."""
        now = self.time_us
        since = now - self._prearm_shown_us
        display = (self._prearm_again and since > PREARM_AGAIN_US) or since > PREARM_DISPLAY_US
        if display:  # the display's clock runs armed or not
            self._prearm_again = False
            self._prearm_shown_us = now
        if self.armed:
            self.prearm_ok = True
            return
        failures = self.prearm_failures()
        self._checked(failures)
        if display:
            for failure in failures:
                self._text(CRITICAL, f"PreArm: {failure}")

    def run_prearm_checks(self) -> int:
        """MAV_CMD_RUN_PREARM_CHECKS: every failure told now."""
        if self.armed:
            return TEMPORARILY_REJECTED
        failures = self.prearm_failures()
        self._checked(failures)
        for failure in failures:
            self._text(CRITICAL, f"PreArm: {failure}")
        return ACCEPTED

    def _checked(self, failures: list[str]) -> None:
        """Note a run of the checks: a pass turned into a failure is told soon (4 s)."""
        if self.prearm_ok and failures:
            self._prearm_again = True
        self.prearm_ok = not failures

    # -- arming -----------------------------------------------------------------------------

    def arm(self, force: bool = False) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM with param1 1 (``force``: param2 2989 or 21196)."""
        if self.armed:
            return ACCEPTED
        if not self.initialised and not force:  # AP_Arming_Copter::run_pre_arm_checks
            self._text(CRITICAL, "Arm: System not initialised")
            return FAILED
        failures = self._mandatory_failures() if force else []
        if not force or failures:  # AP_Arming::arm: a failed forced arming runs them all too
            full = self.prearm_failures()
            self._checked(full)
            if not full and not MODE_INFO[self.mode].allows_arming:
                full = [f"{self.mode} mode not armable"]
            failures += full
        if failures:
            for failure in failures:
                self._text(CRITICAL, f"Arm: {failure}")
            return FAILED
        self.armed = True
        self.auto_armed = False
        self._arm_us = self._disarm_begin_us = self.time_us
        self._ground_us = 0
        self.drone.arm()
        if not force and not self.arming_checks:
            self._text(WARNING, "Warning: Arming Checks Disabled")
        if self.home is not None:  # home, once set, is reset to where the copter arms
            x, y, _ = self.drone.position
            self.home = (x, y)
        self._text(INFO, "Arming motors")
        return ACCEPTED

    def disarm(self, force: bool = False) -> bool:
        """Disarm; refused in flight (not landed) unless ``force``. 'Disarming motors'."""
        if not self.armed:
            return True
        if not force and not self.land_complete:
            return False
        self.armed = self.auto_armed = False
        self.land_complete = True
        self._spool = SHUT_DOWN
        self._text(INFO, "Disarming motors")
        if self.drone.airborne:  # motors off in the air: it falls (SimDrone sinks at its fastest)
            self._falling = True
            x, y, _ = self.drone.position
            self.drone.command(Setpoint(x, y, 0.0,
                                        speed_mps=self.drone.limits.max_descent_rate_mps))
        else:
            self.drone.disarm()
        return True

    def command_disarm(self, force: bool) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM with param1 0 (``force``: param2 21196)."""
        return ACCEPTED if self.disarm(force) else FAILED
