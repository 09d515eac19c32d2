"""What ArduCopter keeps between steps, which every part of its logic reads and writes.

:class:`CopterState` holds the state (set up as :class:`~alligatr.sim.arducopter.ArduCopter`'s
arguments say) and its plain readings: a parameter's value, the texts queued for the message
layer, the battery. The parts (start-up, arming, motors, modes, GUIDED, RTL and LAND, the land
detector, the failsafes, the fence) are its subclasses, put together in
:class:`~alligatr.sim.arducopter.ArduCopter`; they call one another through ``self``, and the
methods they call across parts are declared here for the type checker.
"""

from __future__ import annotations

import math
from collections.abc import MutableMapping
from typing import TYPE_CHECKING

from alligatr.api import Setpoint
from alligatr.sim.arducopter.parameters import DEFAULTS
from alligatr.sim.drone import SimDrone

# The motors' spool states (AP_Motors::SpoolState), in order.
SHUT_DOWN, GROUND_IDLE, SPOOLING_UP, THROTTLE_UNLIMITED, SPOOLING_DOWN = range(5)

_BATTERY_CELLS = 4
_CELL_FULL_V = 4.2
_CELL_EMPTY_V = 3.5
CURRENT_FLYING_A = 15.0
CURRENT_ARMED_A = 2.0
CURRENT_IDLE_A = 0.5


class CopterState:
    """ArduCopter's state; the arguments are :class:`~alligatr.sim.arducopter.ArduCopter`'s."""

    def __init__(self, drone: SimDrone, params: MutableMapping[str, float], *,
                 ekf_ready_s: float = 5.0, imu_settle_s: float = 4.0,
                 start_up_s: float = 0.0) -> None:
        for label, value in (("ekf_ready_s", ekf_ready_s), ("imu_settle_s", imu_settle_s),
                             ("start_up_s", start_up_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{label} must be a number of at least 0, not {value!r}")
        self.drone = drone
        self.params = params
        self._ekf_active_us = round(ekf_ready_s * 0.1e6)
        self._origin_us = round(ekf_ready_s * 0.5e6)
        self._gps_us = round(ekf_ready_s * 1e6)
        self._accels_us = round(imu_settle_s * 0.5e6)
        self._gyros_us = round(imu_settle_s * 1e6)
        self._initialised_us = round(start_up_s * 1e6)  # SITL: about 2 s
        self.initialised = self._initialised_us == 0
        """``ap.initialised``: the start-up is over (heartbeat's status BOOT before)."""
        self.texts: list[tuple[int, str]] = []
        """Texts to send (severity, text), in order: the message layer takes them."""
        self.heartbeat_due = False
        """A mode changed: ArduCopter sends a heartbeat at once."""
        self.time_us = 0
        self.mode = "STABILIZE"  # INITIAL_MODE 0
        self.armed = False
        self.auto_armed = False
        self.land_complete = True
        self.home: tuple[float, float] | None = None  # ENU (x, y)
        self.origin_set = False
        self.ekf_ready = False
        self.prearm_ok = False
        self.gcs_failsafe = False
        self._arm_us = 0
        self._spool = SHUT_DOWN
        self._spool_until_us = 0
        self._ground_us = 0  # how long on the ground (the land detector)
        self._disarm_begin_us = 0
        self._submode = "velaccel"  # GUIDED's: takeoff, pos, velaccel (holding)
        self._takeoff_alt_m = 0.0
        self._takeoff_complete = False
        self._lift_us: int | None = None
        self._target: Setpoint | None = None
        self._falling = False
        self._prearm_next_us = 0
        self._prearm_shown_us = 0
        self._prearm_again = False
        self._gcs_seen_us: int | None = None
        self._gcs_next_us = 0
        self._fence_breaches = 0
        self._recovery_until_us = 0
        self._rtl_stage = ""
        self._rtl_alt_m = 0.0
        self._loiter_until_us = 0
        self._land_xy = (0.0, 0.0)
        self._land_after_us = 0
        self._land_speed_mps = 0.0
        self.consumed_mah = 0.0
        self.current_a = CURRENT_IDLE_A

    # -- reading ----------------------------------------------------------------------------

    def param(self, name: str) -> float:
        """A parameter's value (ArduCopter's default when the table lacks it)."""
        return self.params.get(name, DEFAULTS.get(name, 0.0))

    def battery(self) -> tuple[float, int]:
        """(voltage, remaining percent) of a 4S LiPo drained linearly by the charge used."""
        capacity = self.param("BATT_CAPACITY")
        fraction = 1.0 - self.consumed_mah / capacity if capacity > 0.0 else 1.0
        fraction = min(max(fraction, 0.0), 1.0)
        volts = _BATTERY_CELLS * (_CELL_EMPTY_V + (_CELL_FULL_V - _CELL_EMPTY_V) * fraction)
        return volts - 0.01 * self.current_a, round(fraction * 100.0)

    def _text(self, severity: int, text: str) -> None:
        self.texts.append((severity, text[:50]))

    if TYPE_CHECKING:
        # The methods one part calls of another, as the parts define them.

        def disarm(self, force: bool = False) -> bool:
            """See :meth:`~alligatr.sim.arducopter.arming.Arming.disarm`."""

        def set_mode(self, number: int, failsafe: bool = False) -> bool:
            """See :meth:`~alligatr.sim.arducopter.modes.Modes.set_mode`."""

        def _disarmed_or_landed(self) -> bool: ...
        def _want_spool(self, unlimited: bool) -> None: ...
        def _ground(self) -> None: ...
        def _takeoff_run(self) -> None: ...
        def _start_rtl(self) -> None: ...
        def _rtl_run(self) -> None: ...
        def _start_land(self, x_m: float, y_m: float, pause: bool = False) -> None: ...
        def _land_run(self) -> None: ...
        def _manual_recovery_start(self) -> None: ...
        def _fence_enabled(self) -> bool: ...
        def _within_fence(self, x: float, y: float, z: float) -> bool: ...
        def _breaches(self) -> int: ...
