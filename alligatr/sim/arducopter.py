"""ArduCopter's flight logic, as its source has it: modes, arming, take-off, landing, failsafes.

:class:`ArduCopter` is the autopilot inside :class:`~alligatr.sim.autopilot.SimAutopilot`
without the sockets: the decisions ArduCopter's code makes about what a command does and what
the copter does next, flying a :class:`~alligatr.sim.drone.SimDrone` (its position controller).
No MAVLink bytes and no wall clock here: every input is a method call, time moves only by
:meth:`ArduCopter.step`, and the texts ArduCopter would send wait in :attr:`ArduCopter.texts`
until the message layer sends them (after the command's acknowledgement, as ArduCopter's
queue does).

It follows ArduPilot's master at commit 90700977c5 (ArduCopter 4.7.0-dev, the SITL that
``tests/sitl`` flies against); ``docs/arducopter.md`` lists each behaviour with the
source file and function it comes from and the test that holds it
(:data:`BEHAVIOURS`, generated). In brief:

- **Boot.** The EKF starts, sets its origin (home) at half of ``ekf_ready_s`` and uses GPS at
  ``ekf_ready_s``; the two IMUs become consistent, the accelerometers at half of
  ``imu_settle_s`` and the gyros at ``imu_settle_s`` (SITL: about 20 s, 41 s and 20 s).
- **Pre-arm checks** run once a second while disarmed: their result is SYS_STATUS's
  ``MAV_SYS_STATUS_PREARM_CHECK`` health bit; their failures are told as ``PreArm: ...``
  texts only every 30 s (the first after 30 s of boot), or 4 s after a pass turns into a
  failure. An arming refused is acknowledged FAILED, then told as ``Arm: ...`` texts.
- **The land detector**: ``land_complete`` once the copter has been on the ground for 1 s;
  cleared only by a take-off. Disarmed is always landed.
- **GUIDED**: NAV_TAKEOFF (armed and landed only) waits out the 2 s arming delay and the
  motors' spool-up, lifts off, climbs at ``WPNAV_SPEED_UP`` and completes at the altitude
  (EXTENDED_SYS_STATE: ON_GROUND, TAKEOFF, then IN_AIR). A position target, in any state,
  replaces the take-off (``ModeGuided::set_destination``); while the copter is landed it
  only idles the motors: **a target sent before lift-off cancels the take-off and the copter
  stays on the pad**, to be disarmed by the auto-disarm.
- **Auto-disarm**: armed, landed and the motors at ground idle for ``DISARM_DELAY`` (the
  pilot's throttle stick is down: this simulation has no radio), counted from the arming.
  LAND and RTL's landing disarm as soon as landed at ground idle.
- RTL, LAND, LOITER, the ground-station failsafe (``MAV_GCS_SYSID``) and the fence as
  ArduCopter does them, with their texts.

Not reproduced: RC input and the radio failsafe, missions and AUTO flight, SmartRTL,
polygon fences and the floor, terrain, velocity and acceleration targets, the EKF and battery
failsafes, parameters other than those of :data:`DEFAULTS`' kinds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass

from alligatr.api import Setpoint
from alligatr.sim.drone import SimDrone

__all__ = ["BEHAVIOURS", "MODES", "ArduCopter", "Behaviour"]

# MAVLink's numbers (common.xml), checked against pymavlink's in the tests.
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
CRITICAL, WARNING, NOTICE, INFO = 2, 4, 5, 6
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
FORCE_ARM, FORCE_ARM_DISARM = 2989, 21196  # MAV_CMD_COMPONENT_ARM_DISARM's param2 magic

MODES: Mapping[str, int] = {
    "STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9,
    "POSHOLD": 16, "BRAKE": 17,
}
"""ArduCopter's mode numbers (``custom_mode``, mode.h) of the modes the simulation knows."""

MODE_NAMES: Mapping[int, str] = {number: name for name, number in MODES.items()}


@dataclass(frozen=True)
class _Mode:
    """What ArduCopter's mode class says of itself (mode.h)."""

    requires_gps: bool
    manual_throttle: bool
    allows_arming: bool
    user_takeoff: str  # "always", "pilot" (only when param3 allows it), "never"
    autopilot: bool  # is_autopilot(): the GCS failsafe acts in it


_MODE_INFO: Mapping[str, _Mode] = {
    "STABILIZE": _Mode(False, True, True, "never", False),
    "ALT_HOLD": _Mode(False, False, True, "pilot", False),
    "AUTO": _Mode(True, False, False, "never", True),  # a position in all but NAV_ATTITUDE_TIME
    "GUIDED": _Mode(True, False, True, "always", True),
    "LOITER": _Mode(True, False, True, "always", False),
    "RTL": _Mode(True, False, False, "never", True),
    "LAND": _Mode(False, False, False, "never", True),
    "POSHOLD": _Mode(True, False, True, "always", False),
    "BRAKE": _Mode(True, False, False, "never", False),
}

# Timings of ArduCopter's code (microseconds).
ARMING_DELAY_US = 2_000_000  # config.h ARMING_DELAY_SEC: motors held off after arming
LAND_DETECTOR_US = 1_000_000  # LAND_DETECTOR_TRIGGER_SEC
TAKEOFF_LIFT_US = 300_000  # throttle ramp until the climb is detected (SITL: about 0.3 s)
PREARM_PERIOD_US = 1_000_000  # AP_Arming::update at 1 Hz
PREARM_DISPLAY_US = 30_000_000  # PREARM_DISPLAY_PERIOD
PREARM_AGAIN_US = 4_000_000  # a check that newly fails is told after 4 s
GCS_CHECK_US = 333_333  # failsafe_gcs_check in the 3 Hz loop
FENCE_RECOVERY_US = 10_000_000  # a mode change ignores new breaches for 10 s
LAND_PAUSE_US = 4_000_000  # LAND_WITH_DELAY_MS: a failsafe's LAND hovers first
FENCE_GIVE_UP_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE
TAKEOFF_DONE_M = 0.03  # auto_takeoff's stop distance with the default limits
_REACHED_M = 0.1  # an RTL stage is reached within this (wp_nav's radius is larger)
_RTL_ALT_MIN_M = 0.3  # RTL_ALT_MIN, cm 30

# The motors' spool states (AP_Motors::SpoolState), in order.
SHUT_DOWN, GROUND_IDLE, SPOOLING_UP, THROTTLE_UNLIMITED, SPOOLING_DOWN = range(5)

DEFAULTS: Mapping[str, float] = {
    "ARMING_CHECK": 1.0,  # all checks
    "BATT_CAPACITY": 3300.0,  # mAh
    "BATT_CRT_MAH": 0.0,
    "BATT_CRT_VOLT": 0.0,  # V; 0 disables
    "BATT_FS_CRT_ACT": 0.0,  # 0 none, 1 Land, 2 RTL, ...
    "BATT_FS_LOW_ACT": 0.0,
    "BATT_LOW_MAH": 0.0,
    "BATT_LOW_VOLT": 10.5,  # V (Copter's default)
    "BATT_MONITOR": 0.0,  # 0 disabled (many boards' own defaults set 4)
    "DISARM_DELAY": 10.0,  # s
    "FENCE_ACTION": 1.0,  # RTL or Land
    "FENCE_ALT_MAX": 100.0,  # m
    "FENCE_ALT_MIN": -10.0,  # m
    "FENCE_ENABLE": 0.0,
    "FENCE_MARGIN": 2.0,  # m
    "FENCE_RADIUS": 300.0,  # m
    "FENCE_TYPE": 7.0,  # ceiling, circle, polygon
    "FS_EKF_ACTION": 1.0,  # Land
    "FS_EKF_THRESH": 0.8,
    "FS_GCS_ENABLE": 0.0,
    "FS_GCS_TIMEOUT": 5.0,  # s
    "FS_OPTIONS": 16.0,  # continue in pilot-controlled modes on a GCS failsafe
    "FS_THR_ENABLE": 1.0,  # always RTL
    "LAND_ALT_LOW": 1000.0,  # cm
    "LAND_SPEED": 50.0,  # cm/s
    "LAND_SPEED_HIGH": 0.0,  # cm/s; 0 uses WPNAV_SPEED_DN
    "MAV_GCS_SYSID": 255.0,  # the ground station (SYSID_MYGCS before 4.7)
    "MOT_SPOOL_TIME": 0.5,  # s
    "RTL_ALT": 1500.0,  # cm
    "RTL_ALT_FINAL": 0.0,  # cm; 0 lands
    "RTL_CLIMB_MIN": 0.0,  # cm
    "RTL_CONE_SLOPE": 3.0,
    "RTL_LOIT_TIME": 5000.0,  # ms
    "RTL_SPEED": 0.0,  # cm/s; 0 uses WPNAV_SPEED
    "WPNAV_SPEED": 1000.0,  # cm/s
    "WPNAV_SPEED_DN": 150.0,  # cm/s
    "WPNAV_SPEED_UP": 250.0,  # cm/s
}
"""ArduCopter's defaults for the parameters the simulation keeps (units as ArduCopter's).

A fresh ArduCopter has no ground-station, battery or fence failsafe:
:func:`alligatr.vehicles.preflight.check` refuses to fly it."""

_BATTERY_CELLS = 4
_CELL_FULL_V = 4.2
_CELL_EMPTY_V = 3.5
_CURRENT_FLYING_A = 15.0
_CURRENT_ARMED_A = 2.0
_CURRENT_IDLE_A = 0.5


@dataclass(frozen=True)
class Behaviour:
    """One of ArduCopter's behaviours that the simulation reproduces (``docs/arducopter.md``).

    Attributes:
        what: The behaviour, in a sentence.
        source: Where ArduCopter's source has it: file and function.
        test: The test that holds the simulation to it, ``file::function`` under ``tests/``.
    """

    what: str
    source: str
    test: str


_SIM = "integration/test_sim_autopilot.py::"
BEHAVIOURS: tuple[Behaviour, ...] = (
    Behaviour("Only HEARTBEAT (1 Hz) is sent until a stream is asked for with "
              "MAV_CMD_SET_MESSAGE_INTERVAL (interval in us, 0 the default rate, -1 stops); an "
              "unknown message or a response target is DENIED; HEARTBEAT's own rate can be set.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: GCS_MAVLINK::set_message_interval",
              _SIM + "test_nothing_but_heartbeat_and_statustext_is_streamed_until_asked_for"),
    Behaviour("Until its start-up ends (ap.initialised) the heartbeat's status is BOOT and "
              "arming is refused ('Arm: System not initialised'); then 'ArduPilot Ready', the "
              "mode set to INITIAL_MODE (STABILIZE) again, and, as SITL does, the stream "
              "intervals asked for meanwhile forgotten.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: vehicle_system_status; ArduCopter/system.cpp: "
              "init_ardupilot; ArduCopter/AP_Arming_Copter.cpp: run_pre_arm_checks",
              _SIM + "test_until_its_start_up_ends_it_says_boot_refuses_to_arm_and_then_forgets"
              "_streams"),
    Behaviour("MAV_CMD_REQUEST_MESSAGE sends the message once, after its ACCEPTED; an unknown "
              "one is FAILED.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: handle_command_request_message",
              _SIM + "test_request_message_sends_one_and_unknown_streams_are_refused"),
    Behaviour("No LOCAL_POSITION_NED before the EKF uses GPS; the origin and home are set "
              "before that (EKF3 IMU0 origin set).",
              "libraries/GCS_MAVLink/GCS_Common.cpp: send_local_position; AP_NavEKF3",
              _SIM + "test_local_position_ned_appears_only_once_the_ekf_uses_gps"),
    Behaviour("Pre-arm checks run at 1 Hz: SYS_STATUS's PREARM_CHECK health bit is their "
              "result (set while armed); failures are told as 'PreArm: ...' only every 30 s "
              "from 30 s after boot, or 4 s after a pass turns into a failure.",
              "libraries/AP_Arming/AP_Arming.cpp: AP_Arming::update; "
              "libraries/GCS_MAVLink/GCS.cpp: update_sensor_status_flags",
              _SIM + "test_the_prearm_bit_clears_once_the_sensors_settle_and_prearm_texts"
              "_wait_30_s"),
    Behaviour("Arming refused in the first seconds after boot: FAILED, then 'Arm: Accels "
              "inconsistent', later 'Arm: Gyros inconsistent', 'Arm: AHRS: waiting for home', "
              "'Arm: Need Position Estimate' in GUIDED; the texts come after the acknowledgement.",
              "libraries/AP_Arming/AP_Arming.cpp: AP_Arming::arm, ins_checks, check_failed; "
              "ArduCopter/AP_Arming_Copter.cpp: mandatory_gps_checks",
              _SIM + "test_arming_too_early_is_failed_with_its_reasons_after_the_ack"),
    Behaviour("MAV_CMD_RUN_PREARM_CHECKS: ACCEPTED while disarmed, then every failure as "
              "'PreArm: ...'; TEMPORARILY_REJECTED while armed.",
              "libraries/GCS_MAVLink/GCS_Common.cpp: handle_command_run_prearm_checks",
              _SIM + "test_run_prearm_checks_tells_every_failure_now"),
    Behaviour("Arming in RTL, LAND, BRAKE or AUTO: 'Arm: <MODE> mode not armable'. Arming sends "
              "'Arming motors' after its ACCEPTED and resets home to where the copter stands.",
              "ArduCopter/AP_Arming_Copter.cpp: arm_checks, arm",
              _SIM + "test_arming_in_a_mode_that_cannot_arm_is_refused_and_home_moves_to_the"
              "_copter"),
    Behaviour("Any mode is accepted disarmed; armed, GUIDED, LOITER and RTL need a position "
              "('Mode change to GUIDED failed: requires position'); a refusal is FAILED with its "
              "text after the acknowledgement; a success sends no text but an extra heartbeat. "
              "An unknown mode: 'No such mode N', FAILED. SET_MODE (the message) gets no "
              "acknowledgement.",
              "ArduCopter/mode.cpp: Copter::set_mode, mode_change_failed; "
              "libraries/GCS_MAVLink/GCS_Common.cpp: _set_mode_common",
              _SIM + "test_guided_is_accepted_while_disarmed_and_an_unknown_mode_is_not"),
    Behaviour("NAV_TAKEOFF: accepted armed and landed in GUIDED, LOITER and POSHOLD (ALT_HOLD "
              "only when param3 lets the pilot navigate), to param7 metres above home, above the "
              "current height; FAILED otherwise, without a text.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: handle_MAV_CMD_NAV_TAKEOFF; "
              "ArduCopter/takeoff.cpp: Mode::do_user_takeoff",
              _SIM + "test_takeoff_is_refused_when_disarmed_and_when_not_in_guided"),
    Behaviour("GUIDED's take-off waits out the 2 s arming delay and the spool-up, lifts off, "
              "climbs at WPNAV_SPEED_UP and completes at its altitude: EXTENDED_SYS_STATE "
              "reports ON_GROUND, TAKEOFF, then IN_AIR.",
              "ArduCopter/mode_guided.cpp: ModeGuided::takeoff_run, is_taking_off; "
              "ArduCopter/takeoff.cpp: _AutoTakeoff::run; "
              "ArduCopter/GCS_MAVLink_Copter.cpp: landed_state",
              _SIM + "test_takeoff_in_guided_climbs_reporting_on_ground_takeoff_then_in_air"),
    Behaviour("A position target sent after NAV_TAKEOFF but before lift-off switches GUIDED to "
              "position control, which only idles the motors while landed: the copter stays on "
              "the pad and the auto-disarm disarms it DISARM_DELAY after arming.",
              "ArduCopter/mode_guided.cpp: ModeGuided::set_destination, pos_control_run; "
              "ArduCopter/mode.cpp: is_disarmed_or_landed, make_safe_ground_handling",
              _SIM + "test_the_old_launch_sequence_stays_on_the_pad_and_disarms_as_sitl_does"),
    Behaviour("Position targets (SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED and LOCAL_OFFSET_NED, "
              "position with or without yaw) are flown in GUIDED at WPNAV_SPEED once airborne; "
              "outside GUIDED they are ignored; outside the fence they are dropped, silently.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: handle_message_set_position_target_local_ned; "
              "ArduCopter/mode_guided.cpp: set_destination",
              _SIM + "test_a_target_10_m_north_is_flown_to_in_the_ned_frame"),
    Behaviour("Entering GUIDED in flight stops the copter where it is (velocity control at zero).",
              "ArduCopter/mode_guided.cpp: ModeGuided::init",
              _SIM + "test_guided_entered_in_flight_stops_and_holds"),
    Behaviour("The land detector: landed after 1 s on the ground; disarmed is always landed.",
              "ArduCopter/land_detector.cpp: Copter::update_land_detector",
              _SIM + "test_land_descends_where_it_is_and_disarms"),
    Behaviour("Auto-disarm: armed, landed, at ground idle and the throttle stick down for "
              "DISARM_DELAY (10 s), counted from the arming: 'Disarming motors'.",
              "ArduCopter/motors.cpp: Copter::auto_disarm_check",
              _SIM + "test_an_armed_copter_that_never_takes_off_disarms_after_disarm_delay"),
    Behaviour("Disarming by MAVLink in flight is FAILED without a text unless forced (21196).",
              "ArduCopter/AP_Arming_Copter.cpp: AP_Arming_Copter::disarm",
              _SIM + "test_disarm_in_the_air_is_refused_unless_forced"),
    Behaviour("RTL: climbs to RTL_ALT (at least RTL_CLIMB_MIN more, at most the cone's "
              "RTL_CONE_SLOPE times the distance home and the fence's ceiling less its margin, "
              "never lower), returns at RTL_SPEED, loiters RTL_LOIT_TIME, then lands and "
              "disarms; entered on the ground it stays there.",
              "ArduCopter/mode_rtl.cpp: ModeRTL::compute_return_target, run, land_run",
              _SIM + "test_rtl_climbs_to_rtl_alt_first_then_returns_home_lands_and_disarms"),
    Behaviour("LAND: down at WPNAV_SPEED_DN (or LAND_SPEED_HIGH) above LAND_ALT_LOW and "
              "LAND_SPEED below it, disarmed once landed at ground idle; a failsafe's LAND "
              "hovers 4 s first.",
              "ArduCopter/mode_land.cpp: ModeLand::run; ArduCopter/mode.cpp: "
              "land_run_vertical_control",
              _SIM + "test_land_descends_where_it_is_and_disarms"),
    Behaviour("The ground-station failsafe counts only heartbeats from MAV_GCS_SYSID (a "
              "companion's do not), starts once one was heard, and after FS_GCS_TIMEOUT: RTL "
              "or LAND in GUIDED ('GCS Failsafe'), nothing in pilot modes with FS_OPTIONS bit "
              "4 ('GCS Failsafe - Continuing Pilot Control'), a disarm on the ground ('GCS "
              "Failsafe - Disarming'); 'GCS Failsafe Cleared' when they return.",
              "ArduCopter/events.cpp: failsafe_gcs_check, failsafe_gcs_on_event",
              _SIM + "test_the_gcs_failsafe_returns_home_when_the_gcs_heartbeats_stop"),
    Behaviour("The fence (ceiling and circle about home): a new breach while armed is told "
              "('Circle breached') and switches to RTL (FENCE_ACTION 1), LAND (2) or BRAKE (4), "
              "a disarm when landed; a mode change ignores new breaches for 10 s; arming outside "
              "it is refused ('Arm: Vehicle breaching Circle').",
              "ArduCopter/fence.cpp: Copter::fence_check; "
              "libraries/AC_Fence/AC_Fence.cpp: check, pre_arm_check",
              _SIM + "test_a_fence_breach_returns_home_and_arming_outside_it_is_refused"),
    Behaviour("EXTENDED_SYS_STATE is sent only when asked for; landed_state is ON_GROUND when "
              "landed, LANDING in LAND, TAKEOFF while GUIDED's take-off climbs, else IN_AIR.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: GCS_MAVLINK_Copter::landed_state",
              _SIM + "test_takeoff_in_guided_climbs_reporting_on_ground_takeoff_then_in_air"),
    Behaviour("HEARTBEAT's system_status: CRITICAL in a failsafe, STANDBY when landed, else "
              "ACTIVE; base_mode with CUSTOM_MODE_ENABLED, SAFETY_ARMED when armed.",
              "ArduCopter/GCS_MAVLink_Copter.cpp: base_mode, vehicle_system_status",
              _SIM + "test_heartbeat_is_sent_at_1_hz_with_the_mode_and_the_armed_flag"),
)
"""What the simulation reproduces of ArduCopter, where, and the test (``docs/arducopter.md``)."""


class ArduCopter:
    """ArduCopter's logic flying ``drone``; see the module.

    Args:
        drone: The physics: its position controller flies what this logic decides.
        params: The parameter table (read live: a PARAM_SET takes effect at once).
        ekf_ready_s: When the EKF uses GPS (positions from then; its origin at half of it).
        imu_settle_s: When the gyros are consistent (the accelerometers at half of it).
        start_up_s: When its start-up ends (``ap.initialised``; 0, already over): until then
            its heartbeat says BOOT and arming is refused; then it says "ArduPilot Ready"
            and sets STABILIZE again.
    """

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
        self.current_a = _CURRENT_IDLE_A

    # -- reading ----------------------------------------------------------------------------

    def param(self, name: str) -> float:
        """A parameter's value (ArduCopter's default when the table lacks it)."""
        return self.params.get(name, DEFAULTS.get(name, 0.0))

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

    @property
    def failsafe(self) -> bool:
        """A failsafe is on (HEARTBEAT's system_status CRITICAL)."""
        return self.gcs_failsafe

    @property
    def arming_checks(self) -> bool:
        """ARMING_CHECK is not 0: SYS_STATUS's pre-arm bit is enabled."""
        return self.param("ARMING_CHECK") != 0.0

    def battery(self) -> tuple[float, int]:
        """(voltage, remaining percent) of a 4S LiPo drained linearly by the charge used."""
        capacity = self.param("BATT_CAPACITY")
        fraction = 1.0 - self.consumed_mah / capacity if capacity > 0.0 else 1.0
        fraction = min(max(fraction, 0.0), 1.0)
        volts = _BATTERY_CELLS * (_CELL_EMPTY_V + (_CELL_FULL_V - _CELL_EMPTY_V) * fraction)
        return volts - 0.01 * self.current_a, round(fraction * 100.0)

    def _text(self, severity: int, text: str) -> None:
        self.texts.append((severity, text[:50]))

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
        self.current_a = (_CURRENT_FLYING_A if flying else _CURRENT_ARMED_A if self.armed
                          else _CURRENT_IDLE_A)
        self.consumed_mah += self.current_a * dt_s / 3.6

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

    # -- pre-arm checks ---------------------------------------------------------------------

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
                failures.append(f"Vehicle breaching {_fence_names(breach)}")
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
        return _MODE_INFO[self.mode].requires_gps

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
            if not full and not _MODE_INFO[self.mode].allows_arming:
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

    # -- modes ------------------------------------------------------------------------------

    def set_mode(self, number: int, failsafe: bool = False) -> bool:
        """``Copter::set_mode``: True once in mode ``number``, else False with its text."""
        name = MODE_NAMES.get(number)
        if name is None:
            self._text(WARNING, f"No such mode {number}")
            return False
        if name == self.mode:
            return True
        info = _MODE_INFO[name]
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
        if self.param("FENCE_ACTION") != 0.0 and self._fence_breaches:
            # AC_Fence::manual_recovery_start: only while a fence is breached
            self._recovery_until_us = self.time_us + FENCE_RECOVERY_US
            self._text(INFO, "Manual recovery started")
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

    # -- GUIDED -----------------------------------------------------------------------------

    def takeoff(self, altitude_m: float, pilot_may_navigate: bool = False) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home (``Mode::do_user_takeoff``)."""
        allowed = _MODE_INFO[self.mode].user_takeoff
        if (not self.armed or not self.land_complete or allowed == "never"
                or (allowed == "pilot" and not pilot_may_navigate)
                or not math.isfinite(altitude_m) or altitude_m <= self.drone.position[2]):
            return FAILED
        self.auto_armed = True
        if self.mode == "GUIDED":
            self._submode = "takeoff"
            self._takeoff_alt_m = altitude_m
            self._takeoff_complete = False
            self._lift_us = None
        # In LOITER, POSHOLD and ALT_HOLD the pilot's stick shapes the climb; it is down here,
        # so the take-off is accepted and the copter does not climb (as in a default SITL).
        return ACCEPTED

    def _takeoff_run(self) -> None:
        if not self.armed or not self.auto_armed:
            self._ground()
            return
        self._want_spool(True)
        if self._spool != THROTTLE_UNLIMITED:
            return  # the arming delay, or spooling up
        d = self.drone
        if self.land_complete:
            if self._lift_us is None:
                self._lift_us = self.time_us + TAKEOFF_LIFT_US
            if self.time_us >= self._lift_us:
                self.land_complete = False
                self._ground_us = 0
                x, y, _ = d.position
                d.command(Setpoint(x, y, self._takeoff_alt_m,
                                   speed_mps=self.param("WPNAV_SPEED_UP") / 100.0))
            return
        if (not self._takeoff_complete and abs(d.position[2] - self._takeoff_alt_m)
                <= TAKEOFF_DONE_M and abs(d.velocity[2]) < 0.25):
            self._takeoff_complete = True

    def position_target(self, north_m: float, east_m: float, down_m: float,
                        yaw_ned_rad: float | None, *, offset: bool = False) -> None:
        """A GUIDED position target in LOCAL_NED (``offset``: from the copter), with a yaw."""
        if self.mode != "GUIDED":
            return
        d = self.drone
        if offset:
            x0, y0, z0 = d.position
            north_m, east_m, down_m = north_m + y0, east_m + x0, down_m - z0
        if not all(math.isfinite(v) for v in (north_m, east_m, down_m)):
            return
        if self._fence_enabled() and not self._within_fence(east_m, north_m, -down_m):
            return  # check_destination_within_fence: dropped, the sub-mode goes on
        yaw = None
        if yaw_ned_rad is not None and math.isfinite(yaw_ned_rad):
            yaw = math.remainder(math.pi / 2.0 - yaw_ned_rad, 2.0 * math.pi)
        self._submode = "pos"  # pos_control_start: the take-off, if any, is abandoned
        self._target = Setpoint(east_m, north_m, -down_m, yaw,
                                self.param("WPNAV_SPEED") / 100.0)
        if not self._disarmed_or_landed() and not self._falling:
            d.command(self._target)

    def stop_target(self) -> None:
        """A target GUIDED cannot take (a frame or mask it rejects): ``init(true)``, stop."""
        if self.mode != "GUIDED":
            return
        self._submode, self._target = "velaccel", None
        if self.drone.airborne and not self._falling:
            self.drone.hold()

    # -- RTL and LAND -----------------------------------------------------------------------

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

    # -- failsafes --------------------------------------------------------------------------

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
        info = _MODE_INFO[self.mode]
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
        if _MODE_INFO[self.mode].manual_throttle:
            return True  # STABILIZE with the throttle at zero
        return self.land_complete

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
            self._text(NOTICE, f"{_fence_names(new)} breached")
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


def _fence_names(breaches: int) -> str:
    names = [name for bit, name in ((1, "Max Alt"), (2, "Circle")) if breaches & bit]
    return " and ".join(names)
