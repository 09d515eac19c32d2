"""The simulated autopilot's telemetry: the estimate, the message intervals, every message.

HEARTBEAT goes out at 1 Hz and once more at every mode change; nothing else is streamed until
MAV_CMD_SET_MESSAGE_INTERVAL asks, and MAV_CMD_REQUEST_MESSAGE sends one, after its
acknowledgement. The estimate is the truth plus white noise, drawn every step whatever is sent.
"""

from __future__ import annotations

import math
import random
from typing import TYPE_CHECKING

# MAVLink 2's dialect module, directly (see alligatr.sim.autopilot.routing).
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

from alligatr.geometry import wrap_angle
from alligatr.sim import arducopter
from alligatr.sim.arducopter import MODES, ArduCopter
from alligatr.sim.autopilot.routing import Routing

if TYPE_CHECKING:
    from alligatr.sim.drone import SimDrone

FIRMWARE_VERSION = (4, 7, 0)
"""The ArduCopter version AUTOPILOT_VERSION reports (a development build, as the source)."""

STREAMABLE: frozenset[int] = frozenset({
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS, mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
    mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
})
"""The messages MAV_CMD_SET_MESSAGE_INTERVAL can stream."""

HEARTBEAT_US = 1_000_000  # HEARTBEAT's default interval; every other stream's default is off
_FASTEST_US = 3000  # ArduCopter refuses intervals its 400 Hz loop cannot keep (1 and 2 ms)
_EARTH_RADIUS_M = 6378137.0  # ArduPilot's LATLON_TO_M is this radius's metres per degree
_GUIDED_LIKE = frozenset({"AUTO", "RTL", "LOITER", "GUIDED", "BRAKE", "POSHOLD"})
_SENSORS_PRESENT = (
    mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink2.MAV_SYS_STATUS_SENSOR_GPS | mavlink2.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink2.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink2.MAV_SYS_STATUS_AHRS
    | mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY)
_SENSORS_NEED_EKF = (mavlink2.MAV_SYS_STATUS_SENSOR_GPS | mavlink2.MAV_SYS_STATUS_AHRS
                     | mavlink2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
_PREARM = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
_EKF_FLAGS_BOOTING = (mavlink2.EKF_ATTITUDE | mavlink2.EKF_VELOCITY_VERT
                      | mavlink2.EKF_POS_VERT_ABS | mavlink2.EKF_CONST_POS_MODE)
_EKF_FLAGS_READY = (mavlink2.EKF_ATTITUDE | mavlink2.EKF_VELOCITY_HORIZ
                    | mavlink2.EKF_VELOCITY_VERT | mavlink2.EKF_POS_HORIZ_REL
                    | mavlink2.EKF_POS_HORIZ_ABS | mavlink2.EKF_POS_VERT_ABS
                    | mavlink2.EKF_PRED_POS_HORIZ_REL | mavlink2.EKF_PRED_POS_HORIZ_ABS)


class Streams(Routing):
    """The streams asked for, and the messages they send."""

    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    _copter: ArduCopter
    _rng: random.Random
    _ekf_rng: random.Random
    _position_sigma_m: float
    _velocity_sigma_mps: float
    _intervals_us: dict[int, int]
    _next_due_us: dict[int, int]
    _estimate: tuple[float, float, float, float, float, float]
    _attitude: tuple[float, float, float]
    _rates: tuple[float, float, float]

    def _command_message_interval(self, message_id: int, interval_us: float,
                                  response_target: float) -> int:
        if response_target != 0.0:
            return arducopter.DENIED
        if message_id not in STREAMABLE:
            self._copter.texts.append(  # SITL says so, after the acknowledgement
                (arducopter.INFO, f"No ap_message for mavlink id ({message_id & 0xFFFFFFFF})"))
            return arducopter.DENIED
        if not math.isfinite(interval_us) or interval_us < -1.0:
            return arducopter.DENIED
        if interval_us > 0.0:  # whole milliseconds, 1 ms to 60 s
            interval_us = min(max(interval_us // 1000.0, 1.0), 60_000.0) * 1000.0
        if 0.0 < interval_us < _FASTEST_US:
            return arducopter.DENIED  # "Requested rate ... too fast" (texted in two chunks)
        if interval_us == -1.0 or (interval_us == 0.0
                                   and message_id != mavlink2.MAVLINK_MSG_ID_HEARTBEAT):
            self._intervals_us.pop(message_id, None)  # stopped; 0: Copter's stream rate, 0 Hz
            self._next_due_us.pop(message_id, None)
            return arducopter.ACCEPTED
        interval = HEARTBEAT_US if interval_us == 0.0 else round(interval_us)
        self._intervals_us[message_id] = interval
        self._next_due_us.pop(message_id, None)  # the first goes out at the next step
        return arducopter.ACCEPTED

    def _command_request_message(self, message_id: int) -> int:
        if (message_id not in STREAMABLE
                and message_id != mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
            return arducopter.FAILED
        return arducopter.ACCEPTED

    def _observe(self, dt_s: float) -> None:
        """The estimate of this step: the truth plus noise, drawn whatever is sent."""
        d = self.drone
        x, y, z = d.position
        vx, vy, vz = d.velocity
        g = self._rng.gauss
        ps, vs = self._position_sigma_m, self._velocity_sigma_mps
        self._estimate = (y + g(0.0, ps), x + g(0.0, ps), -z + g(0.0, ps),
                          vy + g(0.0, vs), vx + g(0.0, vs), -vz + g(0.0, vs))
        roll, pitch, yaw = d.roll_rad, d.pitch_rad, wrap_angle(math.pi / 2.0 - d.yaw_rad)
        r0, p0, y0 = self._attitude
        self._rates = ((roll - r0) / dt_s, (pitch - p0) / dt_s, wrap_angle(yaw - y0) / dt_s)
        self._attitude = (roll, pitch, yaw)

    def _send_streams(self) -> None:
        now = self._copter.time_us
        for message_id, interval in list(self._intervals_us.items()):
            due = self._next_due_us.get(message_id, now)
            if now < due:
                continue
            due += interval
            self._next_due_us[message_id] = due if due > now else now + interval
            if self._can_send(message_id):
                self._send_message(message_id)

    def _can_send(self, message_id: int) -> bool:
        if message_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return self._copter.ekf_ready  # no position estimate, no local position
        if message_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            return self._copter.home is not None
        return True

    def _send_message(self, message_id: int) -> None:
        self._write_banner()
        mav, copter = self._mav, self._copter
        ms = self.time_boot_ms
        n, e, dn, vn, ve, vd = self._estimate
        roll, pitch, yaw = self._attitude
        if message_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            beat = (mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    self._base_mode(), MODES[copter.mode], self._system_status())
            mav.heartbeat_send(*beat)
            if self._gcs_mav is not None and mav is not self._gcs_mav:
                self._to_gcs(self._gcs_mav.heartbeat_send, *beat)
        elif message_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            mav.local_position_ned_send(ms, n, e, dn, vn, ve, vd)
        elif message_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            mav.attitude_send(ms, roll, pitch, yaw, *self._rates)
        elif message_id == mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt_mm = 0, 0, 0  # ArduPilot's current location before the origin
            if copter.origin_set:
                lat, lon = self._lat_lon_e7(n, e)
                alt_mm = round((self.home_alt_m - dn) * 1000.0)
            heading = round(math.degrees(yaw) * 100.0) % 36000
            mav.global_position_int_send(ms, lat, lon, alt_mm, round(-dn * 1000.0),
                                         _int16(vn * 100.0), _int16(ve * 100.0),
                                         _int16(vd * 100.0), heading)
        elif message_id == mavlink2.MAVLINK_MSG_ID_SYS_STATUS:
            mav.sys_status_send(*self._sensors(), 150, *self._battery_fields(), 0, 0, 0, 0, 0, 0)
        elif message_id == mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS:
            volts, remaining = copter.battery()
            cells = [round(volts * 1000.0)] + [65535] * 9  # the total in cell 0, as ArduPilot
            mav.battery_status_send(0, mavlink2.MAV_BATTERY_FUNCTION_ALL,
                                    mavlink2.MAV_BATTERY_TYPE_LIPO, 32767, cells,
                                    round(copter.current_a * 100.0),
                                    round(copter.consumed_mah), -1, remaining, 0,
                                    mavlink2.MAV_BATTERY_CHARGE_STATE_OK)
        elif message_id == mavlink2.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            flags = _EKF_FLAGS_READY if copter.ekf_ready else _EKF_FLAGS_BOOTING
            u = self._ekf_rng.uniform
            mav.ekf_status_report_send(flags, 0.02 + u(0, 0.01), 0.01 + u(0, 0.01),
                                       0.01 + u(0, 0.01), 0.02 + u(0, 0.01), 0.0)
        elif message_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            mav.extended_sys_state_send(mavlink2.MAV_VTOL_STATE_MC, copter.landed_state)
        elif message_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            hx, hy = copter.home if copter.home is not None else (0.0, 0.0)
            lat, lon = self._lat_lon_e7(hy, hx)
            mav.home_position_send(lat, lon, round(self.home_alt_m * 1000.0), hy, hx, 0.0,
                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, copter.time_us)
        elif message_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            major, minor, patch = FIRMWARE_VERSION
            version = (major << 24) | (minor << 16) | (patch << 8) | (
                mavlink2.FIRMWARE_VERSION_TYPE_DEV)
            capabilities = (mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                            | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                            | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                            | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
            mav.autopilot_version_send(capabilities, version, 0, 0, 0, [0] * 8, [0] * 8,
                                       [0] * 8, 0, 0, 0)

    def _sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS's present, enabled and health bits (``update_sensor_status_flags``).

        The pre-arm bit is always present, enabled while ARMING_CHECK is not 0, and healthy
        while armed or when the last pre-arm check passed.
        """
        copter = self._copter
        present = _SENSORS_PRESENT | _PREARM
        enabled = _SENSORS_PRESENT if copter.armed else (
            _SENSORS_PRESENT & ~mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
        health = _SENSORS_PRESENT if copter.ekf_ready else _SENSORS_PRESENT & ~_SENSORS_NEED_EKF
        if copter.arming_checks:
            enabled |= _PREARM
            if copter.armed or copter.prearm_ok:
                health |= _PREARM
        return present, enabled, health

    def _battery_fields(self) -> tuple[int, int, int]:
        volts, remaining = self._copter.battery()
        return round(volts * 1000.0), round(self._copter.current_a * 100.0), remaining

    def _base_mode(self) -> int:
        # Built as ArduCopter's GCS_MAVLINK_Copter::base_mode() builds it.
        flags = (mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                 | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
                 | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
        if self._copter.mode in _GUIDED_LIKE:
            flags |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self._copter.armed:
            flags |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        return int(flags)

    def _system_status(self) -> int:
        """``GCS_MAVLINK_Copter::vehicle_system_status``."""
        if self._copter.failsafe:
            return int(mavlink2.MAV_STATE_CRITICAL)
        if not self._copter.initialised:
            return int(mavlink2.MAV_STATE_BOOT)
        if self._copter.land_complete:
            return int(mavlink2.MAV_STATE_STANDBY)
        return int(mavlink2.MAV_STATE_ACTIVE)

    def _lat_lon_e7(self, north_m: float, east_m: float) -> tuple[int, int]:
        lat = self.home_lat_deg + math.degrees(north_m / _EARTH_RADIUS_M)
        scale = math.cos(math.radians(self.home_lat_deg))
        lon = self.home_lon_deg + math.degrees(east_m / (_EARTH_RADIUS_M * scale))
        return round(lat * 1e7), round(lon * 1e7)

    if TYPE_CHECKING:  # SimAutopilot's, read here

        @property
        def drone(self) -> SimDrone:
            """See :attr:`~alligatr.sim.autopilot.SimAutopilot.drone`."""

        @property
        def time_boot_ms(self) -> int:
            """See :attr:`~alligatr.sim.autopilot.SimAutopilot.time_boot_ms`."""


def _int16(value: float) -> int:
    return max(-32768, min(32767, round(value)))
