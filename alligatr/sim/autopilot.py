"""A simulated ArduCopter autopilot that speaks MAVLink 2 over a real socket.

:class:`SimAutopilot` is the MAVLink face of :class:`~alligatr.sim.arducopter.ArduCopter`
(ArduCopter's flight logic, as its source has it) flying a :class:`~alligatr.sim.drone.SimDrone`:
it listens (or connects) on a socket as pymavlink's URLs say (``tcpin:127.0.0.1:5760``,
``udpin:127.0.0.1:14550``, ...), decodes what a companion computer or a ground station sends,
answers as ArduCopter's GCS code does, and streams the telemetry asked for. What a command
*does* is decided in :mod:`alligatr.sim.arducopter`; this module holds the protocol: streams,
acknowledgements, texts, parameters, routing between links.

Frames. The drone flies in the ENU frame of :mod:`alligatr.api` with its origin at the boot
position (the pad): x east, y north, z up, yaw from east counter-clockwise. MAVLink's
LOCAL_NED frame has the same origin (the EKF origin): north = y, east = x, down = -z, and its
yaw is measured from north clockwise, ``yaw_ned = pi/2 - yaw_enu``. The pad's latitude,
longitude and altitude (constructor arguments) place the frame on the Earth for
GLOBAL_POSITION_INT and HOME_POSITION (a flat-Earth offset, as ArduPilot's own).

Time. The autopilot has its own clock, counted in whole microseconds from boot; every message
with a ``time_boot_ms`` carries it. :meth:`SimAutopilot.step` advances it by a given amount
and is deterministic for a given seed and the same messages received (no wall clock is read);
:meth:`SimAutopilot.start` runs it in a background thread at 50 Hz of simulated time, paced at
a multiple of real time or as fast as possible.

The protocol, as ArduCopter's (``libraries/GCS_MAVLink/GCS_Common.cpp``):

* HEARTBEAT at 1 Hz, and once more at every mode change (QUADROTOR, ARDUPILOTMEGA;
  ``base_mode`` with CUSTOM_MODE_ENABLED, and SAFETY_ARMED when armed; ``custom_mode`` the
  mode's number; ``system_status`` CRITICAL in a failsafe, STANDBY when landed, else ACTIVE).
  Nothing else is streamed until MAV_CMD_SET_MESSAGE_INTERVAL asks (interval in
  microseconds, kept in whole milliseconds; -1 stops it; 0 is the default rate, which for all
  but HEARTBEAT is ArduCopter's stream rate, 0 Hz: stopped; another message is DENIED, with
  SITL's "No ap_message for mavlink id (N)"); MAV_CMD_REQUEST_MESSAGE sends one, after its
  acknowledgement (nothing when there is nothing to send, as a position before the EKF has
  one). Streamable: :data:`STREAMABLE`; AUTOPILOT_VERSION on request.
* Every COMMAND_LONG and COMMAND_INT is acknowledged at once; the STATUSTEXTs it causes
  ("Arm: Accels inconsistent", "Arming motors", "Mode change to RTL failed: ...") are
  queued and go out after the acknowledgement, as ArduCopter's text queue sends them.
  SET_MODE (the message) and SET_POSITION_TARGET_LOCAL_NED get no acknowledgement.
* Commands: MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM (force 2989 and 21196),
  MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_CMD_NAV_LAND,
  MAV_CMD_NAV_LOITER_UNLIM, MAV_CMD_RUN_PREARM_CHECKS, MAV_CMD_SET_MESSAGE_INTERVAL,
  MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES; any other is
  UNSUPPORTED.
* SET_POSITION_TARGET_LOCAL_NED: a position with or without a yaw in MAV_FRAME_LOCAL_NED
  (from the EKF origin), LOCAL_OFFSET_NED (from the copter), BODY_NED and BODY_OFFSET_NED
  (from the copter, turned by its yaw); any other frame stops the copter, as ArduCopter's
  ``init(true)`` does. Velocity and acceleration targets are not simulated (ignored).
* The parameter protocol: PARAM_REQUEST_READ (by name or index), PARAM_REQUEST_LIST and
  PARAM_SET (echoed) answer PARAM_VALUE, every value a MAV_PARAM_TYPE_REAL32, sorted by name.
  The table holds ArduCopter's defaults (:data:`ARDUCOPTER_DEFAULTS`) with a field-ready set
  over them (:data:`FIELD_READY`: the ground-station, battery and fence failsafes on), so the
  pre-arm check of :mod:`alligatr.vehicles.preflight` passes for the ALLIGATR mission;
  ``params`` overrides it. A set value takes effect at once.
* Replies go to the peer heard from (pymavlink's ``tcpin`` and ``udpin`` do that); a second
  link (``gcs``) is routed as ArduPilot routes.

Not reproduced: message signing, MAVLink 1, parameter types other than REAL32, the mission
protocol; the estimate is the truth plus white noise (``position_sigma_m``,
``velocity_sigma_mps``) and the EKF's variances are made up. Stream rates above the step rate
are capped at one message per step.

Example::

    from pymavlink import mavutil
    from alligatr.sim.autopilot import SimAutopilot

    with SimAutopilot("tcpin:127.0.0.1:5760") as autopilot:
        autopilot.start(speed=1.0)
        link = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255)
        heartbeat = link.wait_heartbeat(timeout=5)
        link.close()

A port of 0 picks a free one; :attr:`SimAutopilot.port` says which.
"""

from __future__ import annotations

import contextlib
import logging
import math
import random
import threading
import time
from collections.abc import Mapping
from types import TracebackType
from typing import Any

# The simulator is, with alligatr.vehicles.mavlink, a pymavlink importer (STYLE.md's layout). Its
# MAVLink 2 dialect module is used directly rather than through mavutil's process-wide dialect
# selection, so the autopilot always speaks MAVLink 2 whatever MAVLINK20 says.
from pymavlink import mavutil
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

from alligatr.geometry import wrap_angle
from alligatr.sim import arducopter
from alligatr.sim.arducopter import MODE_NAMES, MODES, ArduCopter
from alligatr.sim.drone import DroneLimits, SimDrone

__all__ = ["ARDUCOPTER_DEFAULTS", "FIELD_READY", "MODES", "STREAMABLE", "SimAutopilot"]

_log = logging.getLogger(__name__)

ARDUCOPTER_DEFAULTS: Mapping[str, float] = arducopter.DEFAULTS
"""ArduCopter's defaults for the parameters the simulation keeps (:data:`arducopter.DEFAULTS`)."""

FIELD_READY: Mapping[str, float] = {
    "BATT_CAPACITY": 5000.0,  # the simulated 4S pack
    "BATT_CRT_VOLT": 14.0,  # 3.5 V a cell
    "BATT_FS_CRT_ACT": 1.0,  # Land
    "BATT_FS_LOW_ACT": 2.0,  # RTL
    "BATT_LOW_VOLT": 14.4,  # 3.6 V a cell
    "BATT_MONITOR": 4.0,  # analog voltage and current
    "FENCE_ENABLE": 1.0,
    "FENCE_RADIUS": 100.0,  # m
    "FS_GCS_ENABLE": 1.0,  # RTL
    "WPNAV_SPEED": 500.0,  # cm/s
}
"""The values, over :data:`ARDUCOPTER_DEFAULTS`, that the simulated autopilot boots with: a
copter set up for the field, whose failsafes and fence pass the pre-arm check for the ALLIGATR
mission (``missions/alligatr.yaml``)."""

BACKGROUND_STEP_S = 0.02
"""The simulated time of one step of the background thread (50 Hz)."""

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

_HEARTBEAT_US = 1_000_000  # HEARTBEAT's default interval; every other stream's default is off
_FASTEST_US = 3000  # ArduCopter refuses intervals its 400 Hz loop cannot keep (1 and 2 ms)
_EARTH_RADIUS_M = 6378137.0  # ArduPilot's LATLON_TO_M is this radius's metres per degree
_TCP_READ_BYTES = 4096
_MAX_READS_PER_STEP = 256  # a flood of input cannot stall a step forever
_MAX_LAG_S = 0.5  # the background thread stops catching up when this far behind
_GUIDED_LIKE = frozenset({"AUTO", "RTL", "LOITER", "GUIDED", "BRAKE", "POSHOLD"})
# SET_POSITION_TARGET_LOCAL_NED type_mask groups: one ignored axis ignores the whole vector.
_MASK_POSITION = 0b000000000111
_MASK_VELOCITY = 0b000000111000
_MASK_ACCEL = 0b000111000000
_MASK_FORCE_SET = 0b001000000000
_MASK_YAW = 0b010000000000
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


class SimAutopilot:
    """A simulated ArduCopter on a MAVLink 2 socket, flying a :class:`SimDrone`.

    The socket is opened by the constructor (a ``tcpin`` URL listens at once; the peer is
    accepted at the next step). Nothing happens until :meth:`step` or :meth:`start`. The
    public methods are thread-safe: a test may call :meth:`operator_mode` or read
    :attr:`drone` while the background thread runs (hold the state still with
    :meth:`stop` first when reading several values that must agree).

    Args:
        url: A pymavlink connection URL, e.g. ``tcpin:127.0.0.1:5760`` (listen for one TCP
            peer), ``udpin:127.0.0.1:14550`` (answer whoever sends), ``tcp:host:port`` or
            ``udpout:host:port`` (connect out). Port 0 picks a free port (:attr:`port`).
        system_id: The autopilot's MAVLink system id.
        component_id: Its component id (MAV_COMP_ID_AUTOPILOT1 is 1).
        ekf_ready_s: Seconds after boot when the EKF uses GPS: positions are sent from then
            (its origin, and home, are set at half of it).
        imu_settle_s: Seconds after boot when the two IMUs' gyros are consistent (the
            accelerometers at half of it); arming is refused before ("Arm: Gyros
            inconsistent"). SITL takes about 20 s.
        start_up_s: Seconds after boot when ArduCopter's start-up ends (0: already over, a
            companion that connects to a running autopilot). Until then the heartbeat's
            status is BOOT and arming is refused ("Arm: System not initialised"); at its end
            the mode is set to STABILIZE again and the stream intervals asked for meanwhile
            are forgotten, as SITL does. SITL takes about 2 s.
        home_lat_deg: The pad's latitude: the EKF origin and the first home.
        home_lon_deg: The pad's longitude.
        home_alt_m: The pad's altitude above mean sea level.
        seed: Seed of the estimate's noise; one seed and the same inputs give the same run.
        console_banner: Raw bytes written once, before the first MAVLink byte, when a peer is
            first there, as a serial console prints a boot banner; None writes none.
        params: Parameter values overriding the ones it boots with, :data:`FIELD_READY` over
            :data:`ARDUCOPTER_DEFAULTS` (new names are added).
        limits: The drone's performance limits (SimDrone's defaults when None).
        position_sigma_m: One-sigma white noise on the reported position.
        velocity_sigma_mps: One-sigma white noise on the reported velocity.
        gcs: A second link, for a ground station (``udpout:127.0.0.1:14550`` reaches a
            QGroundControl or MAVProxy listening on its default port; ``udpin:...`` waits for
            one to send). The autopilot routes between its links as ArduPilot does: what
            the companion sends without a target or to another system (STATUSTEXT,
            NAMED_VALUE_FLOAT, its acknowledgements) reaches the ground station, and what the
            ground station sends to another component (the companion's 191) reaches the
            companion; the ground station also gets the autopilot's heartbeat and status
            texts, and its commands to the autopilot are answered on its own link.

    Raises:
        ValueError: For a parameter name longer than MAVLink's 16 characters, a non-finite
            parameter value, a negative ``ekf_ready_s``, ``imu_settle_s`` or noise sigma.
        OSError: When the socket cannot be opened (a port in use, say).
    """

    def __init__(self, url: str, *, system_id: int = 1, component_id: int = 1,
                 ekf_ready_s: float = 5.0, imu_settle_s: float = 4.0, start_up_s: float = 0.0,
                 home_lat_deg: float = 40.0, home_lon_deg: float = -105.0,
                 home_alt_m: float = 1600.0, seed: int = 0,
                 console_banner: bytes | None = None, params: Mapping[str, float] | None = None,
                 limits: DroneLimits | None = None, position_sigma_m: float = 0.02,
                 velocity_sigma_mps: float = 0.02, gcs: str | None = None) -> None:
        for label, sigma in (("position_sigma_m", position_sigma_m),
                             ("velocity_sigma_mps", velocity_sigma_mps)):
            if not (math.isfinite(sigma) and sigma >= 0.0):
                raise ValueError(f"{label} must be a number of at least 0, not {sigma!r}")
        table = {**ARDUCOPTER_DEFAULTS, **FIELD_READY}
        for name, value in (params or {}).items():
            if not 0 < len(name) <= 16:
                raise ValueError(f"parameter name {name!r} must have 1 to 16 characters")
            if not math.isfinite(float(value)):
                raise ValueError(f"parameter {name} must be finite, not {value!r}")
            table[name] = float(value)
        self.url = url
        self.system_id = int(system_id)
        self.component_id = int(component_id)
        self.home_lat_deg = float(home_lat_deg)
        self.home_lon_deg = float(home_lon_deg)
        self.home_alt_m = float(home_alt_m)
        self.seed = int(seed)
        self._params = table
        self._param_names = sorted(table)
        self._copter = ArduCopter(SimDrone((0.0, 0.0), limits=limits), table,
                                  ekf_ready_s=ekf_ready_s, imu_settle_s=imu_settle_s,
                                  start_up_s=start_up_s)
        self._position_sigma_m = float(position_sigma_m)
        self._velocity_sigma_mps = float(velocity_sigma_mps)
        self._banner = bytes(console_banner) if console_banner else None
        self._rng = random.Random(self.seed)  # the estimate's noise: one draw set per step
        self._ekf_rng = random.Random(f"ekf-variances:{self.seed}")  # only when they are sent
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop_event = threading.Event()
        self._thread_error: BaseException | None = None
        self._closed = False

        self._conn: Any = mavutil.mavlink_connection(
            url, source_system=self.system_id, source_component=self.component_id)
        self._mav: Any = mavlink2.MAVLink(self._conn, srcSystem=self.system_id,
                                          srcComponent=self.component_id)
        self._mav.robust_parsing = True  # a console's bytes become BAD_DATA, not exceptions
        self._gcs_conn: Any = None
        self._gcs_mav: Any = None
        if gcs is not None:
            port = gcs.rsplit(":", 1)[-1]
            if gcs.startswith(("udp", "tcp")) and port.isdigit() and not 0 <= int(port) <= 65535:
                raise ValueError(f"port {port} is not a port (0 to 65535)")
            self._gcs_conn = mavutil.mavlink_connection(
                gcs, source_system=self.system_id, source_component=self.component_id)
            self._gcs_mav = mavlink2.MAVLink(self._gcs_conn, srcSystem=self.system_id,
                                             srcComponent=self.component_id)
            self._gcs_mav.robust_parsing = True
        self._companion_mav = self._mav

        self._intervals_us: dict[int, int] = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: _HEARTBEAT_US}
        self._next_due_us: dict[int, int] = {}  # a stream without an entry is due now
        self._estimate = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # n, e, d, vn, ve, vd
        self._attitude = (0.0, 0.0, wrap_angle(math.pi / 2.0 - self.drone.yaw_rad))
        self._rates = (0.0, 0.0, 0.0)

    # -- lifecycle --------------------------------------------------------------------------

    def __enter__(self) -> SimAutopilot:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def start(self, speed: float | None = 1.0) -> None:
        """Run the autopilot in a background daemon thread, 50 Hz steps of simulated time.

        Args:
            speed: Simulated seconds per real second; None runs as fast as it can (then a
                companion's wall-clock heartbeats are far apart in simulated time: see the
                GCS failsafe, or set FS_GCS_ENABLE to 0).

        Raises:
            RuntimeError: If it is already running or closed.
            ValueError: For a speed that is not a positive number.
        """
        if speed is not None and not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"speed must be a positive number or None, not {speed!r}")
        with self._lock:
            if self._closed:
                raise RuntimeError("the autopilot is closed")
            if self._thread is not None:
                raise RuntimeError("the autopilot is already running")
            self._stop_event.clear()
            self._thread_error = None
            self._thread = threading.Thread(target=self._run, args=(speed,),
                                            name="SimAutopilot", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the background thread (if running) and wait for it.

        Raises:
            RuntimeError: If the thread died of an exception (chained to it).
        """
        thread = self._thread
        if thread is None:
            return
        self._stop_event.set()
        thread.join()
        self._thread = None
        error, self._thread_error = self._thread_error, None
        if error is not None:
            raise RuntimeError("the autopilot's background thread failed") from error

    def close(self) -> None:
        """Stop the background thread and close the socket; calling it again does nothing."""
        try:
            self.stop()
        finally:
            with self._lock:
                if not self._closed:
                    self._closed = True
                    self._conn.close()
                    if self._gcs_conn is not None:
                        self._gcs_conn.close()

    @property
    def running(self) -> bool:
        """The background thread is running."""
        return self._thread is not None

    # -- state ------------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The local port of the socket (useful after asking for port 0)."""
        sock = getattr(self._conn, "listen", None) or self._conn.port
        return int(sock.getsockname()[1])

    @property
    def drone(self) -> SimDrone:
        """The simulated drone: the truth, in the ENU frame with its origin at the pad."""
        return self._copter.drone

    @property
    def copter(self) -> ArduCopter:
        """ArduCopter's logic: its mode, arming, take-off and landing state."""
        return self._copter

    @property
    def time_s(self) -> float:
        """Simulated time since boot, seconds."""
        return self._copter.time_us / 1e6

    @property
    def time_boot_ms(self) -> int:
        """Simulated time since boot, milliseconds, as the messages carry it."""
        return self._copter.time_us // 1000

    @property
    def mode(self) -> str:
        """The flight mode's name (a key of :data:`MODES`)."""
        return self._copter.mode

    @property
    def armed(self) -> bool:
        """The autopilot reports itself armed."""
        return self._copter.armed

    @property
    def ekf_ready(self) -> bool:
        """The EKF uses GPS: positions are sent (``ekf_ready_s`` after boot)."""
        return self._copter.ekf_ready

    @property
    def params(self) -> dict[str, float]:
        """A copy of the parameter table."""
        with self._lock:
            return dict(self._params)

    # -- simulation -------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` seconds, deterministically.

        In order: read and handle every message received so far (without blocking), step the
        physics and ArduCopter's logic, then send the texts, the streams and the heartbeat
        that are due. Steps of about 0.02 s give the message rates their resolution; longer
        ones are stable but send at most one message of each stream.

        Raises:
            ValueError: If ``dt_s`` is not positive and finite (or rounds to 0 microseconds).
            RuntimeError: If the background thread is running, or the autopilot is closed.
        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a positive number, not {dt_s!r}")
        dt_us = round(dt_s * 1e6)
        if dt_us <= 0:
            raise ValueError(f"dt_s must be at least a microsecond, not {dt_s!r}")
        if self._thread is not None:
            raise RuntimeError("the autopilot is running in the background; stop() it first")
        with self._lock:
            self._step(dt_us)

    def operator_mode(self, mode: str | int) -> bool:
        """Change the flight mode as the pilot's RC mode switch does: no MAVLink involved.

        Args:
            mode: A mode name (``"LOITER"``) or number (5).

        Returns:
            True if the mode is now ``mode``; False if it is unknown or was refused.
        """
        with self._lock:
            number = _mode_number(mode)
            if number is None:
                return False
            ok = self._copter.set_mode(number)
            self._send_texts()
            return ok

    def _run(self, speed: float | None) -> None:
        step_us = round(BACKGROUND_STEP_S * 1e6)
        period_s = 0.0 if speed is None else BACKGROUND_STEP_S / speed
        deadline = time.monotonic()
        try:
            while not self._stop_event.is_set():
                with self._lock:
                    if self._closed:
                        return
                    self._step(step_us)
                if period_s == 0.0:
                    time.sleep(0)  # let the companion's threads have the interpreter
                    continue
                deadline += period_s
                delay = deadline - time.monotonic()
                if delay > 0.0:
                    self._stop_event.wait(delay)
                elif delay < -_MAX_LAG_S:
                    deadline = time.monotonic()  # far behind: slow down rather than sprint
        except Exception as error:
            _log.exception("SimAutopilot's background thread failed")
            self._thread_error = error

    def _step(self, dt_us: int) -> None:
        if self._closed:
            raise RuntimeError("the autopilot is closed")
        self._receive()  # each command acknowledged as it is handled
        self._send_texts()  # what the handling said, after its acknowledgements
        booting, positioned = not self._copter.initialised, self._copter.ekf_ready
        self._copter.step(dt_us)
        if not positioned and self._copter.ekf_ready:
            # The first position goes out as soon as the EKF has it (its stream was asked for
            # before, and skipped while there was none), before the pre-arm bit says so.
            self._next_due_us.pop(mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, None)
        if booting and self._copter.initialised:
            # As SITL does: the intervals asked for while it booted are forgotten as it starts
            # to run (every stream is set again from the SRn_ parameters, 0 Hz on Copter).
            self._intervals_us = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: _HEARTBEAT_US}
            self._next_due_us.clear()
        self._observe(dt_us / 1e6)
        self._send_texts()
        if self._copter.heartbeat_due:  # a mode change: ArduCopter sends a heartbeat at once
            self._copter.heartbeat_due = False
            self._send_message(mavlink2.MAVLINK_MSG_ID_HEARTBEAT)
        self._send_streams()

    # -- input ------------------------------------------------------------------------------

    def _receive(self) -> None:
        conn = self._conn
        for _ in range(_MAX_READS_PER_STEP):
            data = conn.recv(_TCP_READ_BYTES)  # a tcpin connection accepts its peer here
            self._write_banner()
            if not data:
                if isinstance(data, bytes) and getattr(conn, "listen", None) is not None:
                    self._drop_tcp_peer()
                break
            for msg in self._mav.parse_buffer(bytes(data)) or ():
                self._handle(msg)
                if self._gcs_conn is not None and not self._only_for_me(msg):
                    self._to_gcs(self._gcs_conn.write, msg.get_msgbuf())  # routed on
        if self._gcs_conn is not None:
            self._receive_gcs()

    @staticmethod
    def _to_gcs(send: Any, *args: Any) -> None:
        """Send on the ground station's link: a dead one never stops the autopilot."""
        with contextlib.suppress(OSError, OverflowError):
            send(*args)

    def _receive_gcs(self) -> None:
        """The ground station's messages: ours answered on its link, the rest routed on."""
        for _ in range(_MAX_READS_PER_STEP):
            try:
                data = self._gcs_conn.recv(_TCP_READ_BYTES)
            except OSError:
                break
            if not data:
                break
            for msg in self._gcs_mav.parse_buffer(bytes(data)) or ():
                if msg.get_type() == "BAD_DATA":
                    continue
                if not self._only_for_me(msg):
                    with contextlib.suppress(OSError):
                        self._conn.write(msg.get_msgbuf())  # routed on to the companion
                target = getattr(msg, "target_system", None)
                if target is None or target in (0, self.system_id):
                    self._mav = self._gcs_mav  # replies go back where it came from
                    try:
                        self._handle(msg)
                    finally:
                        self._mav = self._companion_mav

    def _only_for_me(self, msg: Any) -> bool:
        """A message addressed to this autopilot alone (not broadcast, not another's)."""
        target = getattr(msg, "target_system", None)
        if target is None or target != self.system_id:
            return False
        component = getattr(msg, "target_component", None)
        return component is None or component == self.component_id

    def _drop_tcp_peer(self) -> None:
        # pymavlink's tcpin returns b"" at the peer's orderly shutdown (and "" when there is
        # simply nothing to read) but keeps the dead socket; close it, as pymavlink does on a
        # socket error, so that the next peer is accepted.
        conn = self._conn
        if conn.port is not None:
            conn.port.close()
            conn.port = None
            conn.fd = conn.listen.fileno()

    def _write_banner(self) -> None:
        if self._banner is None or not self._has_peer():
            return
        banner, self._banner = self._banner, None
        self._conn.write(banner)

    def _has_peer(self) -> bool:
        conn = self._conn
        if getattr(conn, "listen", None) is not None:  # tcpin: once a peer is accepted
            return conn.port is not None
        if getattr(conn, "udp_server", False):  # udpin: once someone has sent
            return bool(conn.clients)
        return True  # it connected out

    def _is_for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.component_id)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if kind == "HEARTBEAT":
            self._copter.heartbeat_from(msg.get_srcSystem())
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._is_for_me(msg.target_system, msg.target_component):
                self._handle_command(msg, kind == "COMMAND_INT")
        elif kind == "SET_MODE":
            if self._is_for_me(msg.target_system):  # no acknowledgement for the message
                self._copter.command_set_mode(msg.base_mode, msg.custom_mode)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self._is_for_me(msg.target_system, msg.target_component):
                self._handle_position_target(msg)
        elif kind == "PARAM_REQUEST_READ":
            if self._is_for_me(msg.target_system, msg.target_component):
                self._handle_param_read(msg.param_id, msg.param_index)
        elif kind == "PARAM_REQUEST_LIST":
            if self._is_for_me(msg.target_system, msg.target_component):
                for index in range(len(self._param_names)):
                    self._send_param(index)
        elif kind == "PARAM_SET" and self._is_for_me(msg.target_system, msg.target_component):
            self._handle_param_set(msg.param_id, msg.param_value)

    def _handle_command(self, msg: Any, is_int: bool) -> None:
        copter = self._copter
        command = int(msg.command)
        p1, p2, p3 = float(msg.param1), float(msg.param2), float(msg.param3)
        result = arducopter.UNSUPPORTED
        after: int | None = None  # a message REQUEST_MESSAGE sends once the ACK is out
        if command == mavlink2.MAV_CMD_DO_SET_MODE:
            result = copter.command_set_mode(_as_int(p1), _as_int(p2))
        elif command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 == 1.0:
                result = copter.arm(force=p2 in (arducopter.FORCE_ARM,
                                                 arducopter.FORCE_ARM_DISARM))
            elif p1 == 0.0:
                result = copter.command_disarm(force=p2 == arducopter.FORCE_ARM_DISARM)
        elif command == mavlink2.MAV_CMD_NAV_TAKEOFF:
            if is_int and msg.frame != mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT:
                result = arducopter.DENIED
            else:
                result = self._command_takeoff(float(msg.z) if is_int else float(msg.param7),
                                               pilot_may_navigate=p3 != 0.0)
        elif command in _MODE_COMMANDS:
            ok = copter.set_mode(MODES[_MODE_COMMANDS[command]])
            result = arducopter.ACCEPTED if ok else arducopter.FAILED
        elif command == mavlink2.MAV_CMD_RUN_PREARM_CHECKS:
            result = copter.run_prearm_checks()
        elif command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._command_message_interval(_as_int(p1), p2, p3)
        elif command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            result = self._command_request_message(_as_int(p1))
            after = _as_int(p1) if result == arducopter.ACCEPTED else None
        elif command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = arducopter.ACCEPTED
            after = mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        self._ack(command, result, msg)
        if after is not None and self._can_send(after):
            self._send_message(after)  # (a position without an estimate is not sent)

    def _command_takeoff(self, altitude_m: float, *, pilot_may_navigate: bool) -> int:
        return self._copter.takeoff(altitude_m, pilot_may_navigate)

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
        interval = _HEARTBEAT_US if interval_us == 0.0 else round(interval_us)
        self._intervals_us[message_id] = interval
        self._next_due_us.pop(message_id, None)  # the first goes out at the next step
        return arducopter.ACCEPTED

    def _command_request_message(self, message_id: int) -> int:
        if (message_id not in STREAMABLE
                and message_id != mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
            return arducopter.FAILED
        return arducopter.ACCEPTED

    def _handle_position_target(self, msg: Any) -> None:
        copter = self._copter
        if copter.mode != "GUIDED":
            return  # ArduCopter ignores targets outside its guided modes
        frame = int(msg.coordinate_frame)
        if frame not in _TARGET_FRAMES:
            copter.stop_target()  # init(true): stop where it is
            return
        mask = int(msg.type_mask)
        # A vector is used only when none of its bits is set (one ignored axis ignores it).
        position = not mask & _MASK_POSITION
        velocity = not mask & _MASK_VELOCITY
        accel = not mask & _MASK_ACCEL
        if accel and mask & _MASK_FORCE_SET:
            copter.stop_target()
            return
        if velocity or (accel and not position):
            return  # velocity and acceleration targets are not simulated
        offset = frame != mavlink2.MAV_FRAME_LOCAL_NED
        if not position or accel or (offset and not copter.ekf_ready):
            copter.stop_target()  # no position target ArduCopter can take: it stops
            return
        north, east, down = float(msg.x), float(msg.y), float(msg.z)
        yaw: float | None = float(msg.yaw) if not mask & _MASK_YAW else None
        if frame in (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED):
            heading = self._attitude[2]  # forward and right, turned by the yaw alone
            c, s = math.cos(heading), math.sin(heading)
            north, east = north * c - east * s, north * s + east * c
            if yaw is not None:
                yaw += heading
        copter.position_target(north, east, down, yaw, offset=offset)

    def _handle_param_read(self, name: str, index: int) -> None:
        if index >= 0:
            if index < len(self._param_names):
                self._send_param(index)
        elif name in self._params:
            self._send_param(self._param_names.index(name))

    def _handle_param_set(self, name: str, value: float) -> None:
        # An unknown name or a non-finite value is ignored without a reply, as ArduPilot does.
        if name in self._params and math.isfinite(value):
            self._params[name] = float(value)
            self._send_param(self._param_names.index(name))

    # -- output -----------------------------------------------------------------------------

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

    def _send_param(self, index: int) -> None:
        self._write_banner()
        name = self._param_names[index]
        self._mav.param_value_send(name.encode("ascii"), self._params[name],
                                   mavlink2.MAV_PARAM_TYPE_REAL32, len(self._param_names), index)

    def _send_texts(self) -> None:
        """ArduCopter's queued texts, in order, to the companion and the ground station."""
        texts, self._copter.texts = self._copter.texts, []
        for severity, text in texts:
            self._statustext(severity, text)

    def _statustext(self, severity: int, text: str) -> None:
        self._write_banner()
        data = text.encode("ascii", "replace")[:50]
        self._companion_mav.statustext_send(severity, data)
        if self._gcs_mav is not None:
            self._to_gcs(self._gcs_mav.statustext_send, severity, data)

    def _ack(self, command: int, result: int, request: Any) -> None:
        self._write_banner()
        self._mav.command_ack_send(command, result, 0, 0, request.get_srcSystem(),
                                   request.get_srcComponent())


_MODE_COMMANDS: Mapping[int, str] = {
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL",
    mavlink2.MAV_CMD_NAV_LAND: "LAND",
    mavlink2.MAV_CMD_NAV_LOITER_UNLIM: "LOITER",
}
_TARGET_FRAMES = frozenset({mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
                            mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})


def _mode_number(mode: str | int) -> int | None:
    if isinstance(mode, int):
        return mode if mode in MODE_NAMES else None
    return MODES.get(mode.strip().upper())


def _as_int(value: float) -> int:
    """A command parameter as an integer; -1 (no mode, no message) when it is not finite."""
    return int(value) if math.isfinite(value) else -1


def _int16(value: float) -> int:
    return max(-32768, min(32767, round(value)))
