"""ArduCopter's modes: their numbers, what each says of itself, mode changes and ``run()``.

The part :class:`Modes` is ``Copter::set_mode`` (mode.cpp) and each mode's ``init`` and
``run``, which hand over to GUIDED's, RTL's and LAND's own code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from alligatr.sim.arducopter.mavlink_numbers import ACCEPTED, DENIED, FAILED, WARNING
from alligatr.sim.arducopter.state import CopterState

MODES: Mapping[str, int] = {
    "STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
    "POSHOLD": 16, "BRAKE": 17,
}
"""ArduCopter's mode numbers (``custom_mode``, mode.h) of the modes the simulation knows."""

MODE_NAMES: Mapping[int, str] = {number: name for name, number in MODES.items()}


@dataclass(frozen=True)
class ModeInfo:
    """What ArduCopter's mode class says of itself (mode.h)."""

    requires_gps: bool
    manual_throttle: bool
    allows_arming: bool
    user_takeoff: str  # "always", "pilot" (only when param3 allows it), "never"
    autopilot: bool  # is_autopilot(): the GCS failsafe acts in it


MODE_INFO: Mapping[str, ModeInfo] = {
    "STABILIZE": ModeInfo(False, True, True, "never", False),
    "ALT_HOLD": ModeInfo(False, False, True, "pilot", False),
    "AUTO": ModeInfo(True, False, False, "never", True),  # a position in all but NAV_ATTITUDE_TIME
    "GUIDED": ModeInfo(True, False, True, "always", True),
    "LOITER": ModeInfo(True, False, True, "always", False),
    "RTL": ModeInfo(True, False, False, "never", True),
    "LAND": ModeInfo(False, False, False, "never", True),
    "POSHOLD": ModeInfo(True, False, True, "always", False),
    "BRAKE": ModeInfo(True, False, False, "never", False),
}


class Modes(CopterState):
    """Mode changes and each mode's ``run()``, for one step."""

    def set_mode(self, number: int, failsafe: bool = False) -> bool:
        """``Copter::set_mode``: True once in mode ``number``, else False with its text."""
        name = MODE_NAMES.get(number)
        if name is None:
            self._text(WARNING, f"No such mode {number}")
            return False
        if name == self.mode:
            return True
        info = MODE_INFO[name]
        if self.armed:
            why = ""
            if info.requires_gps and not self.ekf_ready:
                why = "requires position"
            elif (name == "RTL" and self.home is None) or name == "AUTO":
                why = "init failed"  # RTL without home; AUTO without a mission
            if why:
                self._text(WARNING, f"Mode change to {name} failed: {why}")
                return False
        self.mode = name
        self.heartbeat_due = True
        self._rtl_stage = ""
        self._manual_recovery_start()
        self._enter(name, failsafe)
        return True

    def _enter(self, name: str, failsafe: bool) -> None:
        d = self.drone
        if self._falling:
            return
        if name == "GUIDED":
            self._submode, self._target = "velaccel", None  # init: stop, zero velocity
        if name == "RTL":
            self._start_rtl()
        elif name == "LAND":
            x, y, _ = d.position
            self._start_land(x, y, pause=failsafe)
        elif d.airborne:
            d.hold()

    def command_set_mode(self, base_mode: int, custom_mode: int) -> int:
        """MAV_CMD_DO_SET_MODE (param1 base_mode, param2 custom_mode)."""
        if not base_mode & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: ArduCopter takes only these
            return DENIED
        return ACCEPTED if self.set_mode(custom_mode) else FAILED

    def _run_mode(self) -> None:
        """The mode's ``run()``, for one step."""
        if self.mode == "GUIDED":
            if self._submode == "takeoff":
                self._takeoff_run()
            elif self._disarmed_or_landed():
                self._ground()
            else:
                self._want_spool(True)
        elif self.mode == "RTL":
            if self._rtl_stage == "land":
                self._land_run()
            elif self._disarmed_or_landed():
                self._ground()
            else:
                self._want_spool(True)
                self._rtl_run()
        elif self.mode == "LAND":
            self._land_run()
        elif self.land_complete:
            self._ground()  # the pilot's stick is down: ground idle, the auto-disarm counts
        else:
            self._want_spool(True)

    def _disarmed_or_landed(self) -> bool:
        return not self.armed or not self.auto_armed or self.land_complete
