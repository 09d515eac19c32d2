"""The simulated autopilot: its construction, clock and step, and its background thread.

:class:`SimAutopilot` puts the message layer's parts together (:mod:`routing
<alligatr.sim.autopilot.routing>`, :mod:`commands <alligatr.sim.autopilot.commands>`,
:mod:`streams <alligatr.sim.autopilot.streams>`, :mod:`parameters
<alligatr.sim.autopilot.parameters>`) around :class:`~alligatr.sim.arducopter.ArduCopter`;
see :mod:`alligatr.sim.autopilot` for the protocol.
"""

from __future__ import annotations

import logging
import math
import random
import threading
import time
from collections.abc import Mapping
from types import TracebackType

# MAVLink 2's dialect module, directly (see alligatr.sim.autopilot.routing).
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

from alligatr.geometry import wrap_angle
from alligatr.sim.arducopter import MODE_NAMES, MODES, ArduCopter
from alligatr.sim.autopilot.commands import Commands
from alligatr.sim.autopilot.parameters import parameter_table
from alligatr.sim.autopilot.streams import HEARTBEAT_US
from alligatr.sim.drone import DroneLimits, SimDrone

_log = logging.getLogger(__name__)

BACKGROUND_STEP_S = 0.02
"""The simulated time of one step of the background thread (50 Hz)."""
_MAX_LAG_S = 0.5  # the background thread stops catching up when this far behind


class SimAutopilot(Commands):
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
        table = parameter_table(params)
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

        self._open_links(url, gcs)

        self._intervals_us: dict[int, int] = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: HEARTBEAT_US}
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
            self._intervals_us = {mavlink2.MAVLINK_MSG_ID_HEARTBEAT: HEARTBEAT_US}
            self._next_due_us.clear()
        self._observe(dt_us / 1e6)
        self._send_texts()
        if self._copter.heartbeat_due:  # a mode change: ArduCopter sends a heartbeat at once
            self._copter.heartbeat_due = False
            self._send_message(mavlink2.MAVLINK_MSG_ID_HEARTBEAT)
        self._send_streams()


def _mode_number(mode: str | int) -> int | None:
    if isinstance(mode, int):
        return mode if mode in MODE_NAMES else None
    return MODES.get(mode.strip().upper())

