"""The MAVLink vehicle: an ArduCopter autopilot flown in GUIDED from a companion computer.

:class:`MavlinkVehicle` (the ``mavlink`` plugin of ``alligatr.vehicles``) talks to the autopilot
over any link pymavlink opens (``/dev/ttyTHS1:57600``, ``udpin:0.0.0.0:14550``,
``tcp:127.0.0.1:5760``). It is the one module of the package, with the simulated autopilot it
is tested against (:mod:`alligatr.sim.autopilot`), that imports pymavlink.

What it does:

- **Handshake.** It sends its own HEARTBEAT at 1 Hz as an onboard controller
  (``MAV_TYPE_ONBOARD_CONTROLLER``, component 191 by default), waits for the autopilot's
  (``heartbeat_timeout``; nothing heard is a :class:`~alligatr.errors.VehicleError` that says
  so, never a hang), and asks for the messages it reads with MAV_CMD_SET_MESSAGE_INTERVAL
  (ArduCopter streams almost nothing until asked): LOCAL_POSITION_NED and ATTITUDE at
  ``rate``, GLOBAL_POSITION_INT and SYS_STATUS at 2 Hz, and HEARTBEAT (the mode) at 5 Hz
  where the autopilot allows it.
- **State.** A reader thread keeps the latest of each message with the autopilot's
  ``time_boot_ms``; :meth:`MavlinkVehicle.state` builds the :class:`~alligatr.api.VehicleState`
  from them, with each source's age. The run's clock (:attr:`MavlinkVehicle.time_s`) is the
  autopilot's own time, not the companion's: phase timers stay right when a simulator runs
  faster than real time.
- **Frames.** The autopilot's LOCAL_NED frame (north, east, down from its EKF origin) and the
  mission's field frame (x, y along the field's sides, z up from the pad's ground) differ by
  the EKF origin's place in the field (``origin``, or surveyed at start: the copter stands on
  the pad) and the mission's ``field.heading``: converted in :class:`~alligatr.geometry.FieldFrame`, and
  nowhere else.
- **Pre-flight.** :meth:`MavlinkVehicle.connect` waits for the position estimate (no
  LOCAL_POSITION_NED before the EKF origin is set), then reads back the failsafe and fence
  parameters and refuses to arm when they contradict the mission
  (:mod:`alligatr.vehicles.preflight`; ``preflight: warn`` only warns).
- **Launch.** :meth:`MavlinkVehicle.launch` switches to GUIDED (and waits for a heartbeat
  that shows it), waits until the autopilot is ready to arm (SYS_STATUS's
  ``MAV_SYS_STATUS_PREARM_CHECK`` healthy in GUIDED, the EKF with a position: ArduCopter's
  own pre-arm checks, whose reasons MAV_CMD_RUN_PREARM_CHECKS asks for), arms, and takes off
  (MAV_CMD_NAV_TAKEOFF) to the bottom of the mission's altitude band. Every command waits for
  its COMMAND_ACK (``command_timeout``, up to ``retries`` more tries); a refusal raises
  :class:`~alligatr.errors.VehicleError` with the autopilot's result and the STATUSTEXT it
  sent after it ("Arm: Need Position Estimate"). An arming refused for a passing reason
  ("Arm: Gyros inconsistent" in the first seconds after boot) is tried again until
  ``arm_timeout``. A refused take-off disarms the copter again. A vehicle already flying in
  GUIDED is taken as it is.
- **The take-off climbs before anything else is sent.** ArduCopter's GUIDED take-off is
  cancelled by the first position target, and while the copter is still on the ground that
  target only idles the motors (``ModeGuided::set_destination``, ``pos_control_run``): the
  copter would stay on the pad and auto-disarm. So :meth:`launch` returns once the take-off
  is accepted, the run's take-off phase and its guards watch the climb, and no setpoint goes
  out until the copter is in the air at the take-off's height (EXTENDED_SYS_STATE's
  ``landed_state`` IN_AIR, the take-off's own completion, and the height within
  ``takeoff_tolerance``). One that has not climbed within ``takeoff_timeout`` is a failure
  (:meth:`MavlinkVehicle.failure`): the copter is disarmed if it is still on the pad, else
  left in ``operator.on_crash``. The pilot can take over during the climb as at any time.
- **Never fight the pilot.** Once launched, a heartbeat in any other mode is a takeover: the
  state reports ``guided=False`` (the engine suspends itself and sends nothing), and no
  setpoint goes out, until the pilot has put the vehicle back in GUIDED *and*
  :meth:`MavlinkVehicle.resume` is called. The vehicle never requests GUIDED again itself.
  Its own mode request is confirmed by a heartbeat in that mode, and a heartbeat delivered
  after a newer one (by its sequence number) is dropped, so a stale heartbeat is never read
  as a switch.
- **Link loss and stale telemetry.** No heartbeat for ``link_timeout`` is a lost link:
  commands stop and the state goes stale (so the engine suspends). ArduCopter has no
  failsafe for a silent companion: it holds the last target, and its own failsafes (the
  ground station's link, the pilot's radio, the battery, the fence) act as configured. When
  heartbeats return, commanding waits for a position message newer than the return. A
  position older than ``telemetry_timeout`` sends nothing either.
- **Setpoints** are SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, position only
  (type mask ``0b110111111000``) or position and yaw (``0b100111111000``), streamed at
  ``setpoint_rate`` (2 to 20 Hz) between the planner's ticks. A setpoint's speed limit is not
  sent (ArduCopter flies GUIDED targets at WPNAV_SPEED). A planner silent for
  ``planner_timeout`` while it has the copter has stopped: the copter is left in the
  mission's ``operator.on_crash`` mode, and :meth:`MavlinkVehicle.cause` says the watchdog
  took it (until GUIDED and :meth:`MavlinkVehicle.resume` give it back).
- **On a crash.** A run that ends on an error, Ctrl-C or a signal while the copter is still in
  GUIDED leaves it in ``operator.on_crash`` (LOITER by default; RTL or LAND): ArduCopter never
  times out a GUIDED target, so a companion computer that stops would leave it hovering until
  its battery failsafe (:meth:`MavlinkVehicle.emergency`).
- **Why a flight ended.** The autopilot disarming the copter, a failsafe or the fence
  taking it, the pilot taking it, the link lost: each is noted with the autopilot's own
  words (the STATUSTEXTs around it), and :meth:`MavlinkVehicle.cause` says it in a sentence
  for the run's summary.
- **Time.** Every timeout and rate is measured on a :class:`~alligatr.clock.Clock` the vehicle
  is handed (the machine's monotonic clock by default; tests hand in a
  :class:`~alligatr.clock.ManualClock`); only the pacing of socket reads is real time.
- **The operator.** Commands a ground station sends to this component
  (:data:`alligatr.operator.MAVLINK_COMMANDS`) are queued for the run
  (:meth:`MavlinkVehicle.operator_requests`) and acknowledged once carried out;
  :meth:`MavlinkVehicle.abort` and :meth:`MavlinkVehicle.release` hand the copter to the
  mission's abort and manual modes. :meth:`MavlinkVehicle.status` and
  :meth:`MavlinkVehicle.telemetry` tell every ground station on the link (STATUSTEXT,
  NAMED_VALUE_FLOAT).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import select
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink import mavutil

from alligatr.api import Setpoint, VehicleState
from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.geometry import FieldFrame
from alligatr.mission.schema import quantity_property
from alligatr.operator import Request, from_mavlink

if TYPE_CHECKING:
    from alligatr.mission.model import Mission

__all__ = ["POSITION_AND_YAW", "POSITION_ONLY", "MavlinkVehicle"]

_FT = 0.3048
_MAV = mavutil.mavlink

POSITION_ONLY = 0b110111111000
"""SET_POSITION_TARGET_LOCAL_NED's type mask for a position: velocity, acceleration, yaw and
yaw rate ignored."""

POSITION_AND_YAW = 0b100111111000
"""The type mask for a position and a yaw."""

GUIDED = "GUIDED"

#: ArduCopter's flight modes by number (pymavlink's table), and numbers by name.
MODE_NAMES: Mapping[int, str] = dict(mavutil.mode_mapping_acm)
MODE_NUMBERS: Mapping[str, int] = {name: number for number, name in MODE_NAMES.items()}

#: The messages asked for, and their rates: None is the ``rate`` parameter (the pose, which
#: the planner and the localizers read); the rest change slowly, and a 57600-baud radio has
#: about 5 kB/s for everything.
_STREAMS: Mapping[str, float | None] = {"LOCAL_POSITION_NED": None, "ATTITUDE": None,
                                        "GLOBAL_POSITION_INT": 2.0, "SYS_STATUS": 2.0}
#: Streams the run reads when the autopilot has them (older firmware may refuse them):
#: EXTENDED_SYS_STATE's landed_state (the take-off's progress; ArduCopter streams it only when
#: asked) and EKF_STATUS_REPORT (readiness to arm).
_OPTIONAL_STREAMS: Mapping[str, float] = {"EXTENDED_SYS_STATE": 2.0, "EKF_STATUS_REPORT": 1.0}
_HEARTBEAT_RATE_HZ = 5.0
_LINK_TELL_S = 10.0  # a lost link is said again this often while it lasts
_STREAM_CHECK_S = 2.0  # a stream asked for that sends nothing this long is asked for again
_SEQ_FRESH_S = 0.5  # the autopilot's messages come far more often than this while it talks
_REASON_WAIT_S = 1.0  # ArduCopter queues a refusal's texts behind its acknowledgement
_PREARM_ASK_S = 5.0  # how often MAV_CMD_RUN_PREARM_CHECKS asks for the reasons while waiting
_ARM_RETRY_S = 1.0  # a passing refusal is tried again after this
#: Texts this close to an incident, in the autopilot's time, are its words: from this long
#: before it (a failsafe speaks, then its mode change comes with the next heartbeat) ...
_NEAR_BEFORE_S = 2.5
_NEAR_AFTER_S = 1.0  # ... to this long after (texts queued behind the heartbeat)
#: Texts that are never an incident's words: pre-arm and EKF chatter, and the arming itself.
_NOT_WORDS = ("PreArm:", "EKF3", "AHRS", "Arming motors")
_ON_PAD_M = 0.3  # below this the copter has not left the pad
#: The EKF_STATUS_REPORT flags a copter needs before it arms to fly on positions.
_EKF_NEEDED = (_MAV.EKF_ATTITUDE | _MAV.EKF_VELOCITY_HORIZ | _MAV.EKF_POS_HORIZ_ABS
               | _MAV.EKF_POS_VERT_ABS)
#: Words of ArduCopter's arming refusals that pass by themselves (sensors settling, the EKF
#: converging, the GPS fix): such a refusal is tried again. Any other (a mode that cannot arm,
#: the safety switch, a failsafe, a fence breach, a parameter) is final.
_PASSING = ("inconsistent", "not healthy", "ekf", "ahrs", "waiting", "position estimate", "gps",
            "initialis", "still", "variance", "glitch", "hdop")
#: Texts that name a failsafe or the fence: a mode change they come with was not the pilot's.
_FAILSAFE_WORDS = ("failsafe", "breach", "fence")
#: ... but not these, which follow a failsafe's end or a pilot's switch.
_NOT_FAILSAFE_WORDS = ("cleared", "enabled", "disabled", "resolved")


@dataclass
class _Takeoff:
    """A take-off under way: the height it climbs to, from where, and since when."""

    altitude_m: float  # above home (where it armed)
    base_m: float  # the height at home, LOCAL_NED's
    since: float  # the clock's time of the command
    deadline: float


class _Refused(VehicleError):
    """A command the autopilot refused, with the reasons it gave (its STATUSTEXTs)."""

    def __init__(self, message: str, reasons: list[str]) -> None:
        super().__init__(message)
        self.reasons = reasons


def _seconds(default: str, description: str) -> dict[str, Any]:
    return quantity_property("time", description, default=default, above=0.0)


def _quiet_pymavlink() -> None:
    """Send pymavlink's chatter to the ``pymavlink`` logger, not to the run's output.

    pymavlink prints its connection tries and reconnects ("Attempting reconnect", "EOF on TCP
    socket", many times a second on a dead link); the vehicle says what matters, once (link
    lost, link back, cannot open).
    """
    log = logging.getLogger("pymavlink")

    def quiet(*args: object, **_: object) -> None:
        log.debug(" ".join(str(a) for a in args))
    mavutil.print = quiet


def serial_device(url: str, baud: int) -> tuple[str, int]:
    """A serial link's device and baud rate from ``/dev/ttyTHS1:57600`` (or ``COM3:57600``).

    pymavlink takes the baud rate apart; a ``device:baud`` URL would otherwise be read as a
    UDP host and port. Anything else comes back as it is, with ``baud``.
    """
    device, sep, rate = url.rpartition(":")
    serial = device.startswith("/dev/") or device.upper().startswith("COM")
    if sep and serial and rate.isdigit():
        return device, int(rate)
    return url, baud


def _quoted(texts: list[str]) -> str:
    """`` ('a'; 'b')`` for a sentence, or ""."""
    return f" ({'; '.join(repr(t) for t in texts)})" if texts else ""


def _passes(reason: str) -> bool:
    """Whether an arming refusal's reason passes by itself (see ``_PASSING``)."""
    words = reason.lower()
    return any(word in words for word in _PASSING)


def _result_name(result: int) -> str:
    entry = _MAV.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"result {result}"


class MavlinkVehicle:
    """An ArduCopter autopilot over MAVLink, flown in GUIDED (see the module).

    Args:
        params: SI units, as the schema below resolves them.
    """

    description: ClassVar[str] = (
        "An ArduCopter autopilot over MAVLink (serial, UDP or TCP), flown in GUIDED; the "
        "pilot's mode switch always wins.")
    params_schema: ClassVar[Mapping[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "required": ["connect"],
        "properties": {
            "connect": {"type": "string", "minLength": 1,
                        "description": "The link, as pymavlink takes it: /dev/ttyTHS1:57600, "
                                       "udpin:0.0.0.0:14550, tcp:127.0.0.1:5760."},
            "baud": {"type": "integer", "minimum": 1, "default": 57600,
                     "description": "A serial link's baud rate (when connect names none)."},
            "system_id": {"type": "integer", "minimum": 1, "maximum": 255, "default": 1,
                          "description": "This computer's MAVLink system id: the vehicle's."},
            "component_id": {"type": "integer", "minimum": 1, "maximum": 255, "default": 191,
                             "description": "This computer's component id (191: onboard "
                                            "computer)."},
            "heartbeat_timeout": _seconds("10 s", "How long to wait for the autopilot's first "
                                          "heartbeat."),
            "ready_timeout": _seconds("60 s", "How long to wait for its position estimate."),
            "arm_timeout": _seconds("60 s", "How long to wait for the autopilot to be ready to "
                                    "arm (its pre-arm checks pass in GUIDED), retrying an "
                                    "arming refused for a passing reason."),
            "takeoff_timeout": _seconds("30 s", "How long the take-off may take to climb to the "
                                        "bottom of the band; then it has failed (the copter "
                                        "is disarmed if it is still on the pad)."),
            "takeoff_tolerance": {"x-quantity": "length", "default": "0.5 m", "x-min": 0.0,
                                  "description": "How far below the take-off's height the "
                                                 "climb counts as done (with the autopilot's "
                                                 "IN_AIR)."},
            "link_timeout": _seconds("3 s", "No heartbeat for this long: the link is lost."),
            "link_lost_timeout": _seconds("60 s", "A link lost this long ends the run: the "
                                          "copter is its pilot's and its failsafes' by then."),
            "command_timeout": _seconds("1.5 s", "How long to wait for each acknowledgement."),
            "retries": {"type": "integer", "minimum": 0, "default": 2,
                        "description": "Tries after the first for a command not acknowledged."},
            "rate": quantity_property("frequency", "The telemetry rate asked of the autopilot.",
                                      default="10 Hz", above=0.0),
            "setpoint_rate": quantity_property(
                "frequency", "How often the latest setpoint is sent to the autopilot, between "
                "the planner's ticks too: a steady stream inside ArduCopter's 2 to 20 Hz.",
                default="10 Hz", minimum=2.0, maximum=20.0),
            "planner_timeout": _seconds("2 s", "No new setpoint from the planner for this long "
                                        "while it has the copter: the planner has stopped, and "
                                        "the copter is left in the mission's operator.on_crash "
                                        "mode."),
            "telemetry_timeout": _seconds("1 s", "A position estimate older than this: no "
                                          "setpoint goes out."),
            "preflight": {"enum": ["refuse", "warn"], "default": "refuse",
                          "description": "Before arming, the autopilot's failsafe and fence "
                                         "parameters are read and checked against the "
                                         "mission: refuse to arm when they contradict it, or "
                                         "only warn (for a bench test)."},
            "takeoff": {"type": "boolean", "default": True,
                        "description": "On start, switch to GUIDED, arm and take off to the "
                                       "bottom of the band (false: the vehicle must already "
                                       "fly in GUIDED)."},
            "origin": {"type": "array", "items": {"x-quantity": "length"}, "minItems": 2,
                       "maxItems": 2,
                       "description": "Where the autopilot's EKF origin is in the field frame. "
                                      "Default: surveyed at start, the copter standing on "
                                      "the pad (the mission's home); a copter already flying "
                                      "takes the EKF origin as the pad."},
            "altitude_sigma": {"x-quantity": "length", "default": "8.2 ft", "x-min": 0.0,
                               "description": "One-sigma error of the reported height, for "
                                              "the localizers."},
            "attitude_sigma": {"x-quantity": "angle", "default": "2 deg", "x-min": 0.0,
                               "description": "One-sigma error of each attitude angle."},
        },
    }

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        self._clock = clock
        self.url = str(params["connect"])
        self.baud = int(params.get("baud", 57600))
        self.system_id = int(params.get("system_id", 1))
        self.component_id = int(params.get("component_id", 191))
        self.heartbeat_timeout_s = float(params.get("heartbeat_timeout", 10.0))
        self.ready_timeout_s = float(params.get("ready_timeout", 60.0))
        self.arm_timeout_s = float(params.get("arm_timeout", 60.0))
        self.takeoff_timeout_s = float(params.get("takeoff_timeout", 30.0))
        self.takeoff_tolerance_m = float(params.get("takeoff_tolerance", 0.5))
        self.link_timeout_s = float(params.get("link_timeout", 3.0))
        self.link_lost_timeout_s = float(params.get("link_lost_timeout", 60.0))
        self.command_timeout_s = float(params.get("command_timeout", 1.5))
        self.retries = int(params.get("retries", 2))
        self.rate_hz = float(params.get("rate", 10.0))
        self.takeoff = bool(params.get("takeoff", True))
        self.setpoint_rate_hz = float(params.get("setpoint_rate", 10.0))
        self.planner_timeout_s = float(params.get("planner_timeout", 2.0))
        self.telemetry_timeout_s = float(params.get("telemetry_timeout", 1.0))
        self.preflight = str(params.get("preflight", "refuse"))
        # The mission's operator modes (set by start): on a crash, abort and manual.
        self.on_crash = "LOITER"
        self.abort_mode = "RTL"
        self.manual_mode = "LOITER"
        origin = params.get("origin")
        self._origin: tuple[float, float] | None = (
            None if origin is None else (float(origin[0]), float(origin[1])))
        self.frame: FieldFrame | None = None
        self.altitude_sigma_m = float(params.get("altitude_sigma", 8.2 * _FT))
        self.attitude_sigma_rad = float(params.get("attitude_sigma", math.radians(2.0)))
        self._conn: Any = None
        # Every read and write of the link goes under _io (never held while waiting): pymavlink
        # connections are not thread-safe, and a reconnecting one must not be entered twice.
        self._io = threading.Lock()
        self._mode_lock = threading.Lock()  # one hand-over of the mode at a time
        # Senders waiting for _io: the reader, which takes it for every message, lets them in
        # first (a plain lock is not fair, and a busy link would starve them).
        self._writers_waiting = 0
        self._waiting_lock = threading.Lock()
        self._lock = threading.Condition()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._target = (1, 1)
        # What the reader thread keeps (under _lock): the latest of each message, the wall
        # time it came, the autopilot's clock, acknowledgements and status texts.
        self._latest: dict[str, Any] = {}
        self._boot_s: float | None = None
        self._boot_wall = 0.0
        self._heartbeat_wall = -math.inf
        self._mode = ""
        self._armed = False
        self._acks: dict[int, tuple[int, float]] = {}
        self._texts: list[tuple[float, str]] = []
        self._events: list[str] = []
        self._launched = False
        self._taken_over = False
        self._link_lost_wall: float | None = None
        self._link_told = -math.inf  # when the lost link was last said
        self._fresh_after_wall = -math.inf
        self._refused = False
        self._closed = False
        self._mission: Mission | None = None
        # The setpoint stream (under _lock): the latest SET_POSITION_TARGET_LOCAL_NED's
        # arguments, when the planner last gave one and when commanding was last refused.
        self._stream: tuple[Any, ...] | None = None
        self._setpoint_wall: float | None = None
        self._held_back_wall = -math.inf
        # Operator commands from ground stations, and those awaiting the run's answer.
        self._requests: list[Request] = []
        self._pending: set[tuple[int, int, int, str]] = set()
        self._answered: dict[tuple[int, int, int, str], tuple[bool, float]] = {}
        self._handed_to = ""  # the mode this computer handed the copter to, if it did
        self._params: dict[str, float] = {}
        self._text_id = 0
        self._newest_heartbeat: int | None = None  # the latest heartbeat's number
        self._newest_seq: tuple[int, float] | None = None  # the newest message's, and when
        # Every STATUSTEXT (the clock's time, severity, text): the words around an incident.
        self._all_texts: list[tuple[float, int, str]] = []
        self._optional_streams: set[str] = set()  # the optional streams the autopilot took
        self._asked: dict[str, tuple[int, float]] = {}  # stream: message id, interval (us)
        self._asked_again: dict[str, float] = {}  # stream: when it was last asked for (again)
        self._streams_set = False  # connect() has asked for every stream
        self._takeoff: _Takeoff | None = None  # a take-off climbing: no setpoint until done
        self._failure = ""  # why the flight cannot go on (a take-off that did not climb)
        self._handing_to = ""  # a hand-over of the mode under way: its heartbeat is ours ...
        self._handing_until = math.inf  # ... until this long after it gave up on its ack
        self._own_disarm = False  # this computer disarmed the copter (a failed take-off)
        # What took the copter from the mission (the clock's time and the mode then).
        # A disarm seen after the launch: when, the mode, during the take-off, the height.
        self._disarmed: tuple[float, str, bool, float] | None = None
        self._left_guided: tuple[float, str] | None = None  # a mode change not ours
        self._watchdog = ""  # the planner's watchdog handed the copter over: why

    # -- the link ---------------------------------------------------------------------------

    def start(self, mission: Mission) -> None:
        """Connect, check, then launch: :meth:`connect` and :meth:`launch` (see the module).

        Raises:
            VehicleError: See :meth:`connect` and :meth:`launch`.
        """
        self.connect(mission)
        self.launch()

    def connect(self, mission: Mission) -> None:
        """Open the link, wait for the autopilot and its estimate, and check its parameters.

        Raises:
            VehicleError: The link cannot be opened, nothing answers within
                ``heartbeat_timeout``, the estimate is not ready within ``ready_timeout``, or
                the failsafe and fence parameters contradict the mission (``preflight``).
        """
        self._mission = mission
        self.on_crash = mission.operator.on_crash
        self.abort_mode = mission.operator.abort_mode
        self.manual_mode = mission.operator.manual_mode
        try:
            # pymavlink prints its retries ("Connection refused sleeping") to stdout: kept out
            # of the run's output, which says it once, in the error.
            device, baud = serial_device(self.url, self.baud)
            _quiet_pymavlink()
            self._conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=self.system_id,
                source_component=self.component_id, autoreconnect=True)
            # A lost TCP peer is tried again once per read, not six times a second apart
            # with the link's lock held: the reader paces the tries.
            if hasattr(self._conn, "reconnect_delay"):
                self._conn.retries, self._conn.reconnect_delay = 0, 0.0
        except Exception as exc:  # pymavlink raises what the OS says (OSError, SerialException)
            raise VehicleError(f"cannot open {self.url}: {' '.join(str(exc).split())}") from exc
        self._spawn(self._read_loop, "mavlink-reader")
        self._spawn(self._heartbeat_loop, "mavlink-heartbeat")
        self._wait(lambda: self._heartbeat_wall > -math.inf, self.heartbeat_timeout_s,
                   f"no heartbeat from an autopilot on {self.url} within "
                   f"{self.heartbeat_timeout_s:g} s: is it powered, and is this the right "
                   "port and baud rate?")
        for name, hz in _STREAMS.items():
            self._ask_stream(name, hz or self.rate_hz)
        # Heartbeats carry the mode: at 1 Hz a pilot's takeover would be seen up to a second
        # late. Faster if the autopilot agrees; at its own rate if it does not.
        with contextlib.suppress(VehicleError):
            self._command(_MAV.MAV_CMD_SET_MESSAGE_INTERVAL, "stream HEARTBEAT",
                          _MAV.MAVLINK_MSG_ID_HEARTBEAT, 1e6 / _HEARTBEAT_RATE_HZ)
        for name, hz in _OPTIONAL_STREAMS.items():
            with contextlib.suppress(VehicleError):
                self._ask_stream(name, hz)
                self._optional_streams.add(name)
        with self._lock:
            # From now on the heartbeat thread may ask again: not before, since an
            # acknowledgement tells only its command, and connect() waits for its own.
            self._streams_set = True
        self._wait(lambda: "LOCAL_POSITION_NED" in self._latest and "ATTITUDE" in self._latest,
                   self.ready_timeout_s,
                   f"the autopilot on {self.url} sent no position estimate within "
                   f"{self.ready_timeout_s:g} s: its EKF has no origin yet (no GPS fix?)")
        self._survey(mission)
        self._preflight(mission)

    def _survey(self, mission: Mission) -> None:
        """Place the field on LOCAL_NED: ``origin`` as given, or the pad where the copter is."""
        home, heading = mission.field.home_m, mission.field.heading_rad
        with self._lock:
            if self._origin is not None:
                self.frame = FieldFrame(self._origin, heading)
                return
            p = self._latest["LOCAL_POSITION_NED"][0]
            if -float(p.z) > 0.5:  # flying already: the EKF origin is taken as the pad
                self.frame = FieldFrame(home, heading)
                self._events.append("flying at connect: the EKF origin is taken as the pad")
                return
            dx, dy = FieldFrame((0.0, 0.0), heading).vector_to_field(p.x, p.y)
            self.frame = FieldFrame((home[0] - dx, home[1] - dy), heading)
            self._events.append(f"the pad is {math.hypot(p.x, p.y):.1f} m from the EKF origin "
                                f"(north {p.x:.1f} m, east {p.y:.1f} m)")

    def launch(self) -> None:
        """GUIDED, ready, armed, and the take-off under way (unless flying already).

        Returns once the take-off is accepted: the climb is watched from then on (no
        setpoint goes out until it is done; :meth:`failure` says when it fails).

        Raises:
            VehicleError: The autopilot refuses the mode, is not ready to arm within
                ``arm_timeout``, or refuses the arming or the take-off (its reason quoted).
        """
        assert self._mission is not None, "connect() first"
        if self.takeoff:
            with self._lock:
                flying = self._armed and self._in_the_air()
            if flying:  # taken as it is: into GUIDED, no arming and no take-off
                if self._mode != GUIDED:
                    self._set_mode(GUIDED)
            else:
                self._launch(self._mission.field.altitude_min_m)
        with self._lock:
            self._launched = True
            self._taken_over = self._taken_over or self._mode != GUIDED
        self._spawn(self._setpoint_loop, "mavlink-setpoints")

    def _preflight(self, mission: Mission) -> None:
        """Read the failsafe and fence parameters and check them against ``mission``."""
        from alligatr.vehicles import preflight

        def send(name: str) -> None:
            self._send("param_request_read_send", *self._target, name.encode(), -1)

        def wait_value(name: str, timeout_s: float) -> float | None:
            deadline = self._clock.now() + timeout_s
            with self._lock:
                while name not in self._params:
                    left = deadline - self._clock.now()
                    if left <= 0.0:
                        return None
                    self._clock.wait(self._lock, min(left, 0.05))
                return self._params[name]

        values = preflight.read_parameters(send, wait_value, preflight.PARAMETERS,
                                           timeout_s=self.command_timeout_s,
                                           retries=self.retries)
        rate = mission.planner.rate_hz
        if self.planner_timeout_s < 3.0 / rate:  # the watchdog must outlast three ticks
            self.planner_timeout_s = 3.0 / rate
        # The fence is centred on home, which ArduCopter sets where it arms: on the pad.
        findings = preflight.check(values, mission, origin=mission.field.home_m)
        refusals = [f for f in findings if f.severity == "refuse"]
        with self._lock:
            for f in findings:
                if f.severity == "warn" or self.preflight == "warn":
                    self._events.append(f"preflight: {f.message}")
        if refusals and self.preflight == "refuse":
            raise VehicleError(
                "not arming: the autopilot's parameters contradict the mission:\n"
                + preflight.describe(refusals)
                + "\n(fix them in the ground station; --preflight warn only warns)")

    def _in_the_air(self) -> bool:
        """Whether the autopilot says the copter flies (call under the lock).

        IN_AIR, taking off or landing; with no EXTENDED_SYS_STATE, above 0.5 m.
        """
        state = self._latest.get("EXTENDED_SYS_STATE")
        if state is not None:
            return state[0].landed_state in (_MAV.MAV_LANDED_STATE_IN_AIR,
                                             _MAV.MAV_LANDED_STATE_TAKEOFF,
                                             _MAV.MAV_LANDED_STATE_LANDING)
        return self._height_m() > 0.5

    def _still_ours(self) -> bool:
        """Whether the launch may go on: no mode change since its GUIDED (under the lock)."""
        return not self._taken_over and self._mode == GUIDED

    def _launch(self, altitude_m: float) -> None:
        self._set_mode(GUIDED)
        with self._lock:
            # From the launch's GUIDED on, a mode change is the pilot's (or a failsafe's).
            self._launched = True
            self._taken_over = False
        if not self._armed:
            self._arm()
        with self._lock:
            if not self._still_ours():  # armed, then taken: the pilot's, on the pad
                self._events.append(f"not taking off: the copter is in {self._mode}")
                return
            base = self._height_m()
        try:
            self._command(_MAV.MAV_CMD_NAV_TAKEOFF, f"take-off to {altitude_m:.1f} m",
                          0, 0, 0, 0, 0, 0, altitude_m)
        except VehicleError as refused:
            # A retry whose first try was accepted (its acknowledgement lost) is refused:
            # the copter is already climbing. Only a copter still on the ground failed.
            with self._lock:
                self._clock.wait_for(self._lock, lambda: self._climbing(base), 0.2)
                climbing = self._climbing(base)
            if not climbing:
                # It was armed for this take-off: spinning propellers on the pad help nobody.
                raise VehicleError(f"{refused}; {self._disarm_on_pad()}") from refused
        now = self._clock.now()
        with self._lock:
            if not self._still_ours():  # taken during the command: the take-off is theirs
                self._events.append(f"take-off accepted, but the copter is in {self._mode}")
                return
            self._takeoff = _Takeoff(altitude_m, base, now, now + self.takeoff_timeout_s)
            self._events.append(f"taking off to {altitude_m:.1f} m: no setpoint until it is "
                                "in the air there")

    def _disarm_on_pad(self) -> str:
        """Disarm a copter that did not leave the pad; what came of it, for a message."""
        with self._lock:
            if self._in_the_air():  # never a disarm in the air, whatever the height says
                return "not disarmed: the autopilot says it is in the air"
            self._own_disarm = True
        try:
            self._command(_MAV.MAV_CMD_COMPONENT_ARM_DISARM, "disarming", 0.0)
        except VehicleError as exc:
            return f"and {exc}"
        return "disarmed again"

    def _arm(self) -> None:
        """Wait until the autopilot is ready, then arm; a passing refusal is tried again."""
        deadline = self._clock.now() + self.arm_timeout_s
        self._wait_ready(deadline)
        while True:
            self._not_taken("arming")
            try:
                self._command(_MAV.MAV_CMD_COMPONENT_ARM_DISARM, "arming", 1.0)
                break
            except _Refused as refused:
                passing = refused.reasons and all(_passes(r) for r in refused.reasons)
                if not passing or self._clock.now() + _ARM_RETRY_S > deadline:
                    raise
                with self._lock:
                    self._events.append(f"arming refused ({'; '.join(refused.reasons)}): "
                                        "trying again")
                    self._clock.wait_for(self._lock, lambda: self._closed, _ARM_RETRY_S)
        self._wait(lambda: self._armed, self.command_timeout_s * (self.retries + 1),
                   "the autopilot acknowledged arming but reports itself disarmed")
        with self._lock:
            self._own_disarm = False
            self._disarmed = None

    def _not_taken(self, what: str) -> None:
        """Raise if the copter left the launch's GUIDED: the pilot (or a failsafe) has it."""
        with self._lock:
            if self._still_ours():
                return
            mode = self._mode
            at = self._left_guided[0] if self._left_guided is not None else self._clock.now()
            who = self._taker(at)
        raise VehicleError(f"not {what}: {who} took the copter to {mode} during the launch")

    def _wait_ready(self, deadline: float) -> None:
        """Wait for the autopilot's own readiness to arm, saying what it waits for.

        ArduCopter runs its pre-arm checks once a second and reports their result in
        SYS_STATUS (``MAV_SYS_STATUS_PREARM_CHECK``: enabled unless ARMING_CHECK is 0,
        healthy when they pass, in the mode it is in now: GUIDED needs a position); its
        reasons come as ``PreArm:`` texts, every 30 s by itself, at once when asked with
        MAV_CMD_RUN_PREARM_CHECKS. The EKF's flags (EKF_STATUS_REPORT, where streamed) must
        show a position.

        Raises:
            VehicleError: Not ready by ``deadline``, with the last reasons heard.
        """
        guided_at = self._clock.now()
        asked = -math.inf
        told = ""
        while True:
            self._not_taken("arming")
            with self._lock:
                why = self._not_ready(guided_at)
                if why and why != told and not why.startswith("no "):
                    told = why
                    self._events.append(f"waiting for the autopilot to be ready to arm: {why}")
            if not why:
                return
            now = self._clock.now()
            if now >= deadline:
                raise VehicleError(f"the autopilot was not ready to arm within "
                                   f"{self.arm_timeout_s:g} s: {why}")
            if now - asked >= _PREARM_ASK_S:  # the reasons now, not in 30 s
                asked = now
                self._send("command_long_send", *self._target,
                           _MAV.MAV_CMD_RUN_PREARM_CHECKS, 0, 0, 0, 0, 0, 0, 0, 0)
            with self._lock:
                self._clock.wait(self._lock, min(0.1, max(deadline - now, 0.0)))

    def _not_ready(self, since: float) -> str:
        """What the autopilot is not ready in, or "" (call under the lock)."""
        status = self._latest.get("SYS_STATUS")
        # The checks run once a second: a SYS_STATUS from the first second in GUIDED may
        # still show those of the mode before (GUIDED needs a position, STABILIZE does not).
        if status is None or status[1] < since + 1.0:
            return "no SYS_STATUS from GUIDED yet"
        msg = status[0]
        bit = _MAV.MAV_SYS_STATUS_PREARM_CHECK
        enabled, healthy = msg.onboard_control_sensors_enabled, msg.onboard_control_sensors_health
        if enabled & bit and not healthy & bit:
            reasons = self._prearm_reasons()
            return "its pre-arm checks fail" + (f" ({'; '.join(reasons)})" if reasons else "")
        ekf = self._latest.get("EKF_STATUS_REPORT")
        if "EKF_STATUS_REPORT" in self._optional_streams and ekf is None:
            return "no EKF_STATUS_REPORT yet"
        if ekf is not None and (ekf[0].flags & _EKF_NEEDED != _EKF_NEEDED
                                or ekf[0].flags & _MAV.EKF_CONST_POS_MODE):
            return f"its EKF has no position yet (EKF_STATUS_REPORT flags 0x{ekf[0].flags:x})"
        return ""

    def _prearm_reasons(self) -> list[str]:
        """The latest burst of ``PreArm:`` texts, each once (call under the lock)."""
        bursts = [(at, text) for at, _, text in self._all_texts if text.startswith("PreArm:")]
        if not bursts:
            return []
        last = bursts[-1][0]
        return list(dict.fromkeys(text for at, text in bursts if last - at <= 0.5))

    def _set_mode(self, name: str) -> None:
        number = MODE_NUMBERS[name]
        self._command(_MAV.MAV_CMD_DO_SET_MODE, f"mode {name}",
                      _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        # The acknowledgement may come before the first heartbeat in the new mode: only a
        # heartbeat that shows it confirms the change.
        self._wait(lambda: self._mode == name, self.command_timeout_s * (self.retries + 1),
                   f"the autopilot acknowledged mode {name} but its heartbeats still show "
                   f"{self._mode}")

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _ask_stream(self, name: str, hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for ``name`` at ``hz`` (at most ``rate``), noted."""
        message_id = getattr(_MAV, f"MAVLINK_MSG_ID_{name}")
        interval_us = 1e6 / min(hz, self.rate_hz)
        self._command(_MAV.MAV_CMD_SET_MESSAGE_INTERVAL, f"stream {name}", message_id,
                      interval_us)
        with self._lock:
            self._asked[name] = (message_id, interval_us)
            self._asked_again[name] = self._clock.now()  # its first messages are on the way

    def _ask_again(self) -> None:
        """Ask again for each stream asked for that has sent nothing for a while.

        ArduCopter acknowledges an interval asked for while it starts up (its heartbeat's
        status BOOT) and then sets every stream from its ``SRn_`` parameters as it starts to
        run, forgetting it; an autopilot that reboots forgets them all. Only while its
        heartbeats come (a silent link is the link's loss, not a stream's), at most every
        ``_STREAM_CHECK_S`` a stream, without awaiting the acknowledgement: the messages
        are what count. LOCAL_POSITION_NED is asked for again until the EKF has a position,
        which does no harm.
        """
        now = self._clock.now()
        again = []
        with self._lock:
            if not self._streams_set or now - self._heartbeat_wall > _STREAM_CHECK_S:
                return
            for name, (message_id, interval_us) in self._asked.items():
                got = self._latest.get(name)
                quiet = got is None or now - got[1] > max(_STREAM_CHECK_S, 3e-6 * interval_us)
                if quiet and now - self._asked_again.get(name, -math.inf) >= _STREAM_CHECK_S:
                    self._asked_again[name] = now
                    again.append((message_id, interval_us))
        for message_id, interval_us in again:
            self._send("command_long_send", *self._target, _MAV.MAV_CMD_SET_MESSAGE_INTERVAL,
                       0, message_id, interval_us, 0, 0, 0, 0, 0)

    def _wait(self, done: Callable[[], bool], timeout_s: float, failure: str) -> None:
        deadline = self._clock.now() + timeout_s
        with self._lock:
            while not done():
                left = deadline - self._clock.now()
                if left <= 0.0:
                    raise VehicleError(failure)
                self._clock.wait(self._lock, min(left, 0.1))

    def _command(self, command: int, what: str, *params: float,
                 retries: int | None = None) -> None:
        """Send COMMAND_LONG and wait for its acknowledgement, retrying; raise on refusal."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        tries = (self.retries if retries is None else retries) + 1
        for attempt in range(tries):
            sent = self._clock.now()
            # A command waits for the link (a setpoint would rather be dropped): one that
            # never went out cannot be acknowledged.
            self._send("command_long_send", *self._target, command, attempt, *values,
                       wait_s=self.command_timeout_s)
            deadline = sent + self.command_timeout_s
            with self._lock:
                while True:
                    ack = self._acks.get(command)
                    if ack is not None and ack[1] >= sent:
                        break
                    left = deadline - self._clock.now()
                    if left <= 0.0:
                        ack = None
                        break
                    self._clock.wait(self._lock, min(left, 0.05))
                if ack is None:
                    continue
                result = ack[0]
                if result in (_MAV.MAV_RESULT_ACCEPTED, _MAV.MAV_RESULT_IN_PROGRESS):
                    return
                # The autopilot says why in STATUSTEXTs queued behind the acknowledgement.
                self._clock.wait_for(self._lock, functools.partial(self._reasons_since, sent),
                                     _REASON_WAIT_S)
                # The rest of the burst: 50 ms on the clock, whoever notifies meanwhile.
                self._clock.wait_for(self._lock, lambda: self._closed, 0.05)
                reasons = self._reasons_since(sent)
            why = f" ({'; '.join(reasons)})" if reasons else " (it gave no reason)"
            raise _Refused(f"{what} refused by the autopilot: {_result_name(result)}{why}",
                           reasons)
        raise VehicleError(f"{what}: no acknowledgement from the autopilot after "
                           f"{tries} tries of {self.command_timeout_s:g} s")

    def _reasons_since(self, sent: float) -> list[str]:
        """The warnings the autopilot sent since ``sent``, each once (call under the lock)."""
        return list(dict.fromkeys(text for at, text in self._texts if at >= sent))

    def _send(self, method: str, *args: Any, wait_s: float = 0.05) -> bool:
        """One message out (``self._conn.mav.<method>(*args)``); whether it went.

        Never raises and never waits long: a link that is down or reconnecting drops the
        message (the reader notices the silence), so no caller, the run's loop least of all,
        is held up by the radio.
        """
        with self._waiting_lock:
            self._writers_waiting += 1
        try:
            got = self._io.acquire(timeout=wait_s)
        finally:
            with self._waiting_lock:
                self._writers_waiting -= 1
        if not got:
            return False
        try:
            if getattr(self._conn, "port", True) is None:
                return False  # a TCP link between reconnects: the reader tries, not a sender
            getattr(self._conn.mav, method)(*args)
            return True
        except Exception:  # OSError, and what a reconnecting pymavlink raises mid-way
            return False
        finally:
            self._io.release()

    def _heartbeat_loop(self) -> None:
        while True:
            self._send("heartbeat_send", _MAV.MAV_TYPE_ONBOARD_CONTROLLER,
                       _MAV.MAV_AUTOPILOT_INVALID, 0, 0, _MAV.MAV_STATE_ACTIVE)
            self._ask_again()
            if self._clock.sleep(self._stop, 1.0):
                return

    def _read_loop(self) -> None:
        """Read every message (non-blocking, under ``_io``; waiting outside it)."""
        while not self._stop.is_set():
            msg = None
            for _ in range(100):  # at most 50 ms: a count left behind must not stop reading
                if not self._writers_waiting:
                    break
                time.sleep(0.0005)
            with self._io:
                try:
                    msg = self._conn.recv_match(blocking=False)
                    failed = False
                except Exception:  # OSError, a reconnect's errors, bytes it cannot parse
                    msg, failed = None, True
                port = getattr(self._conn, "port", None)  # a reconnect replaces the socket
                try:
                    fd = port.fileno() if port is not None else None
                except Exception:  # a closed serial port says so by raising
                    fd = None
            if failed:
                self._stop.wait(0.2)  # a dead link: try again five times a second
                continue
            if msg is None:
                try:
                    select.select([fd], [], [], 0.05) if fd is not None else time.sleep(0.01)
                except (OSError, ValueError, TypeError):  # a closed or replaced descriptor
                    time.sleep(0.05)
                continue
            try:
                self._read(msg)
            except Exception:  # a malformed message must not end the reading
                continue

    def _read(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if (kind == "COMMAND_LONG" and msg.target_system == self.system_id
                and msg.target_component == self.component_id):
            self._operator_command(msg)  # from a ground station, routed by the autopilot
            return
        if (self._heartbeat_wall > -math.inf
                and msg.get_srcSystem() != self._target[0]):
            return  # another system on the link (a ground station): not ours to read
        with self._lock:
            if kind == "HEARTBEAT" and not self._from_autopilot(msg):
                return
            if (msg.get_srcSystem(), msg.get_srcComponent()) == self._target:
                self._note_seq(msg.get_seq())
            self._take(kind, msg)
            self._lock.notify_all()

    def _from_autopilot(self, msg: Any) -> bool:
        """Whether a heartbeat is the autopilot's own, and current (call under the lock).

        The first heartbeat from an autopilot (not a ground station, a camera or another
        companion: their heartbeats say MAV_AUTOPILOT_INVALID) names the target; after that
        only the target's count, and not one delivered after a newer one.
        """
        if self._heartbeat_wall == -math.inf:
            if msg.autopilot == _MAV.MAV_AUTOPILOT_INVALID or msg.type in (
                    _MAV.MAV_TYPE_GCS, _MAV.MAV_TYPE_ONBOARD_CONTROLLER):
                return False
            self._target = (msg.get_srcSystem(), msg.get_srcComponent())
            return not self._overtaken(msg.get_seq())
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self._target:
            return False  # a camera, a gimbal, another component of the vehicle
        return not self._overtaken(msg.get_seq())

    def _operator_command(self, msg: Any) -> None:
        """A ground station's COMMAND_LONG to this computer: an operator command, or not ours.

        Known commands (:data:`alligatr.operator.MAVLINK_COMMANDS`) are queued for the run,
        which acknowledges each once it has carried it out; a repeat of one still waiting
        (a ground station retrying) is not queued twice. Anything else is UNSUPPORTED.
        """
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        command = int(msg.command)
        name = from_mavlink(command, float(msg.param1))
        if name is None:
            self._acknowledge(command, _MAV.MAV_RESULT_UNSUPPORTED, sender)
            return
        key = (*sender, command, name)
        now = self._clock.now()
        with self._lock:
            if key in self._pending:
                return  # a retry of one the run has not carried out yet
            answered = self._answered.get(key)
            if answered is not None and msg.confirmation > 0 and now - answered[1] < 5.0:
                retry = answered[0]  # a retry of one answered already: the same answer
            else:
                retry = None
                self._pending.add(key)
        if retry is not None:
            self._acknowledge(command, _MAV.MAV_RESULT_ACCEPTED if retry
                              else _MAV.MAV_RESULT_DENIED, sender)
            return

        def reply(accepted: bool, outcome: str) -> None:
            with self._lock:
                self._pending.discard(key)
                self._answered[key] = (accepted, self._clock.now())
            self._acknowledge(command, _MAV.MAV_RESULT_ACCEPTED if accepted
                              else _MAV.MAV_RESULT_DENIED, sender)

        with self._lock:
            self._requests.append(Request(name, f"gcs {sender[0]}/{sender[1]}", reply))
            self._lock.notify_all()

    def _acknowledge(self, command: int, result: int, to: tuple[int, int]) -> None:
        if self._mavlink2():
            self._send("command_ack_send", command, result, 0, 0, to[0], to[1])
        else:  # MAVLink 1 has no target in an acknowledgement
            self._send("command_ack_send", command, result)

    def _mavlink2(self) -> bool:
        return getattr(self._conn, "WIRE_PROTOCOL_VERSION", "2.0") != "1.0"

    def _note_seq(self, seq: int) -> None:
        """Keep the newest sequence number among the autopilot's messages (call under lock)."""
        now = self._clock.now()
        newest = self._newest_seq
        if newest is None or now - newest[1] > _SEQ_FRESH_S or 0 < (seq - newest[0]) % 256 < 128:
            self._newest_seq = (seq, now)

    def _overtaken(self, seq: int) -> bool:
        """Whether a heartbeat numbered ``seq`` is older than the newest heartbeat (lock).

        Every MAVLink message carries its sender's sequence number (mod 256). A heartbeat
        delivered late, after a newer one (a radio's late retransmission, a reordering
        network), shows the mode the copter was in before, and would read as the pilot
        switching again: it is dropped. Older means behind both the newest heartbeat's
        number and the newest number of any of the autopilot's messages, by less than half
        the circle, while those messages still flow (the newest came within half a second):
        consecutive messages are a few numbers apart, so the counter's wrapping is never
        mistaken for age, at any rate, and after a silence the first heartbeat counts.
        """
        newest = self._newest_seq
        heartbeat = self._newest_heartbeat
        stale = (newest is not None and heartbeat is not None
                 and self._clock.now() - newest[1] <= _SEQ_FRESH_S
                 and 0 < (newest[0] - seq) % 256 < 128
                 and 0 <= (heartbeat - seq) % 256 < 128)
        if not stale:
            self._newest_heartbeat = seq
        return stale

    def _take(self, kind: str, msg: Any) -> None:
        now = self._clock.now()
        if kind == "HEARTBEAT":
            self._take_heartbeat(msg, now)
            return
        if kind == "COMMAND_ACK":
            self._acks[msg.command] = (msg.result, now)
            return
        if kind == "STATUSTEXT":
            text = msg.text.rstrip("\x00").strip()
            said = self._autopilot_s(now)
            self._all_texts = [*self._all_texts[-49:], (said, int(msg.severity), text)]
            if msg.severity <= _MAV.MAV_SEVERITY_WARNING:  # the reasons; not INFO chatter
                self._texts = [*self._texts[-19:], (now, text)]
            return
        if kind == "PARAM_VALUE":
            self._params[str(msg.param_id).rstrip("\x00")] = float(msg.param_value)
            return
        time_boot_ms = getattr(msg, "time_boot_ms", None)
        if time_boot_ms is not None:
            before = self._latest.get(kind)
            if before is not None and time_boot_ms < before[0].time_boot_ms:
                return  # an older message, overtaken on the link: the newer one stands
            boot_s = time_boot_ms / 1000.0
            if self._boot_s is None or boot_s >= self._boot_s:
                self._boot_s, self._boot_wall = boot_s, now
        self._latest[kind] = (msg, now)
        if kind in ("LOCAL_POSITION_NED", "EXTENDED_SYS_STATE") and self._takeoff is not None:
            self._watch_takeoff()

    def _take_heartbeat(self, msg: Any, now: float) -> None:
        """The autopilot's heartbeat: the link, the mode and the arming (under the lock)."""
        if self._link_lost_wall is not None:
            self._events.append(f"link back after {now - self._link_lost_wall:.1f} s")
            self._link_lost_wall = None
            self._fresh_after_wall = now
        self._heartbeat_wall = now
        mode = MODE_NAMES.get(msg.custom_mode, f"mode {msg.custom_mode}")
        if mode != self._mode:
            if self._mode:
                self._events.append(f"mode {self._mode} -> {mode}")
            self._mode = mode
            ours = (bool(self._handing_to) and mode == self._handing_to
                    and now <= self._handing_until)
            if self._launched and mode != GUIDED and not self._taken_over and ours:
                # This computer's hand-over, whether or not its acknowledgement came: the
                # copter is the new mode's (back in GUIDED, it waits for resume()).
                self._taken_over = True
                self._handed_to = mode
                self._takeoff = None
            if self._launched and mode != GUIDED and not self._taken_over and not ours:
                self._taken_over = True
                self._left_guided = (self._autopilot_s(now), mode)
                if self._takeoff is not None:  # ArduCopter's take-off ends with GUIDED
                    self._takeoff = None
                taker = self._taker(self._left_guided[0])
                self._events.append(f"{taker} has the vehicle ({mode}): no setpoints until it "
                                    "is back in GUIDED and resumed")
        armed = bool(msg.base_mode & _MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        if self._armed and not armed and self._launched and self._disarmed is None:
            self._disarmed = (self._autopilot_s(now), mode, self._takeoff is not None,
                              self._height_m())
            self._takeoff = None
        self._armed = armed

    def _autopilot_s(self, now: float) -> float:
        """The autopilot's time at the clock's ``now`` (call under the lock).

        Its latest ``time_boot_ms`` run on since, or ``now`` before it sent one.
        """
        if self._boot_s is None:
            return now
        return self._boot_s + (now - self._boot_wall)

    @staticmethod
    def _near(t: float, at: float) -> bool:
        return at - _NEAR_BEFORE_S <= t <= at + _NEAR_AFTER_S

    def _taker(self, at: float) -> str:
        """Who took the copter to ``mode``: a failsafe its texts name, else the pilot."""
        words = self._failsafe_texts(at)
        return f"the autopilot's failsafe{_quoted(words)}" if words else "the pilot"

    def _failsafe_texts(self, at: float) -> list[str]:
        """The failsafe and fence texts near ``at`` (call under the lock)."""
        return list(dict.fromkeys(
            text for t, _, text in self._all_texts
            if self._near(t, at) and any(w in text.lower() for w in _FAILSAFE_WORDS)
            and not any(w in text.lower() for w in _NOT_FAILSAFE_WORDS)))

    def _texts_near(self, at: float) -> list[str]:
        """What the autopilot said near ``at``, but for its pre-arm chatter (under the lock)."""
        return list(dict.fromkeys(
            text for t, _, text in self._all_texts
            if self._near(t, at) and not text.startswith(_NOT_WORDS)))

    def _watch_takeoff(self) -> None:
        """The take-off is done once in the air at its height (call under the lock)."""
        t = self._takeoff
        position = self._latest.get("LOCAL_POSITION_NED")
        if t is None or position is None:
            return
        climbed = -float(position[0].z) - t.base_m
        state = self._latest.get("EXTENDED_SYS_STATE")
        if "EXTENDED_SYS_STATE" in self._optional_streams:
            # ArduCopter's own word: IN_AIR once its take-off is complete (TAKEOFF before).
            in_air = (state is not None and state[1] > t.since
                      and state[0].landed_state == _MAV.MAV_LANDED_STATE_IN_AIR)
        else:
            in_air = True  # an autopilot without it: the height alone
        if in_air and climbed >= t.altitude_m - self.takeoff_tolerance_m:
            self._takeoff = None
            self._events.append(f"take-off done: in the air at {climbed:.1f} m")
            self._lock.notify_all()

    def _takeoff_state(self) -> str:
        """How the take-off stands, for a message (call under the lock)."""
        t = self._takeoff
        climbed = self._height_m() - (t.base_m if t is not None else 0.0)
        state = self._latest.get("EXTENDED_SYS_STATE")
        names = {_MAV.MAV_LANDED_STATE_ON_GROUND: "on the ground",
                 _MAV.MAV_LANDED_STATE_TAKEOFF: "taking off",
                 _MAV.MAV_LANDED_STATE_IN_AIR: "in the air",
                 _MAV.MAV_LANDED_STATE_LANDING: "landing"}
        said = f", the autopilot says {names.get(state[0].landed_state, 'nothing')}" if (
            state is not None) else ""
        of = f" of {t.altitude_m:.1f} m" if t is not None else ""
        return f"{round(climbed, 1) + 0.0:.1f} m{of}{said}"  # + 0.0: never "-0.0 m"

    def _climbing(self, base_m: float) -> bool:
        """Whether the copter climbs from ``base_m`` (LOCAL_NED's height at the command)."""
        with self._lock:
            got = self._latest.get("LOCAL_POSITION_NED")
            return got is not None and (-float(got[0].z) - base_m > 0.2
                                        or float(got[0].vz) < -0.1)

    def _height_m(self) -> float:
        got = self._latest.get("LOCAL_POSITION_NED")
        return -float(got[0].z) if got is not None else 0.0

    # -- the Vehicle protocol ---------------------------------------------------------------

    @property
    def taking_off(self) -> bool:
        """The take-off is climbing: no setpoint goes out until it is in the air."""
        with self._lock:
            return self._takeoff is not None

    @property
    def time_s(self) -> float:
        """The autopilot's clock: its latest ``time_boot_ms``, run on by the wall clock since."""
        with self._lock:
            if self._boot_s is None:
                return 0.0
            return self._autopilot_s(self._clock.now())

    def state(self) -> VehicleState | None:
        """The autopilot's estimate, or None before it has sent a position and an attitude.

        ``time_s`` is the position message's ``time_boot_ms``: stale when the link is lost.
        ``guided`` is false from a takeover until :meth:`resume`.
        """
        with self._lock:
            self._check_link()
            position = self._latest.get("LOCAL_POSITION_NED")
            attitude = self._latest.get("ATTITUDE")
            frame = self.frame
            if position is None or attitude is None or frame is None:
                return None
            p, a = position[0], attitude[0]
            x, y, z = frame.to_field(p.x, p.y, p.z)
            vx, vy = frame.vector_to_field(p.vx, p.vy)
            battery = None
            status = self._latest.get("SYS_STATUS")
            if status is not None and status[0].battery_remaining >= 0:
                battery = status[0].battery_remaining / 100.0
            lat = lon = None
            fix = self._latest.get("GLOBAL_POSITION_INT")
            if fix is not None and (fix[0].lat or fix[0].lon):  # 0, 0: no global position
                lat, lon = fix[0].lat / 1e7, fix[0].lon / 1e7
            now = self._clock.now()
            ages = {name: now - got[1] for name, got in self._latest.items()}
            ages["HEARTBEAT"] = now - self._heartbeat_wall
            return VehicleState(
                time_s=p.time_boot_ms / 1000.0, x_m=x, y_m=y, z_m=z,
                vx_mps=vx, vy_mps=vy, vz_mps=-float(p.vz),
                roll_rad=float(a.roll), pitch_rad=float(a.pitch),
                yaw_rad=frame.yaw_to_field(float(a.yaw)),
                armed=self._armed, mode=self._mode,
                guided=self._mode == GUIDED and not self._taken_over, battery=battery,
                altitude_sigma_m=self.altitude_sigma_m, attitude_sigma_rad=self.attitude_sigma_rad,
                latitude_deg=lat, longitude_deg=lon, ages_s=ages)

    def _check_link(self) -> None:
        now = self._clock.now()
        if (self._link_lost_wall is None and self._heartbeat_wall > -math.inf
                and now - self._heartbeat_wall > self.link_timeout_s):
            self._link_lost_wall = self._heartbeat_wall
            self._link_told = now
            self._events.append(f"link lost: no heartbeat for {self.link_timeout_s:g} s; not "
                                "commanding (the copter holds its last target until the "
                                "pilot or its failsafes act)")
        elif self._link_lost_wall is not None and now - self._link_told >= _LINK_TELL_S - 1e-6:
            self._link_told = now  # said again while it lasts: silence is not an answer
            self._events.append(
                f"link still lost: no heartbeat for {now - self._link_lost_wall:.0f} s (the "
                f"run ends at {self.link_lost_timeout_s:g} s)")

    def _may_command(self) -> str:
        """Why no setpoint may go out now, or "" (call under the lock)."""
        self._check_link()
        if self._conn is None or self._closed:
            return "the vehicle is closed"
        if self._failure:
            return self._failure
        if self._link_lost_wall is not None:
            return "the link is lost"
        position = self._latest.get("LOCAL_POSITION_NED")
        if position is None or position[1] < self._fresh_after_wall:
            return "waiting for a fresh position"
        if self._clock.now() - position[1] > self.telemetry_timeout_s:
            return f"the position estimate is older than {self.telemetry_timeout_s:g} s"
        if self._handed_to:
            return f"the copter was handed to {self._handed_to}"
        if self._mode != GUIDED:
            return f"the copter is in {self._mode}, not GUIDED"
        if self._taken_over:
            return "the copter is back in GUIDED, but not resumed"
        if not self._armed:
            return "the copter is disarmed"
        if self._takeoff is not None:
            return f"the take-off is climbing ({self._takeoff_state()})"
        return ""

    def command(self, setpoint: Setpoint) -> None:
        """Send ``setpoint`` as a LOCAL_NED position target, unless commanding is not allowed.

        Nothing goes out while the pilot has the vehicle, the link is lost, the estimate is
        stale, or no position has come since the link returned; the first refusal of a run of
        them is an event. The setpoint is then streamed at ``setpoint_rate`` until the next.
        None goes out while a hand-over of the mode is under way, so none can follow the mode
        command onto the link and land in the new mode.
        """
        if not self._mode_lock.acquire(blocking=False):
            return
        try:
            self._command_locked(setpoint)
        finally:
            self._mode_lock.release()

    def _command_locked(self, setpoint: Setpoint) -> None:
        with self._lock:
            if not self._may_send():
                return
            assert self.frame is not None
            north, east, down = self.frame.to_ned(setpoint.x_m, setpoint.y_m, setpoint.z_m)
            yaw = setpoint.yaw_rad
            with_yaw = yaw is not None and math.isfinite(yaw)
            self._stream = (_MAV.MAV_FRAME_LOCAL_NED,
                            POSITION_AND_YAW if with_yaw else POSITION_ONLY, north, east, down,
                            0, 0, 0, 0, 0, 0,
                            self.frame.yaw_to_ned(yaw) if with_yaw and yaw is not None
                            else 0.0, 0)
            self._setpoint_wall = self._clock.now()
            message = self._setpoint_message()
        if message is not None:
            self._send("set_position_target_local_ned_send", *message)

    def _may_send(self) -> bool:
        """Whether a setpoint may go out now; the first refusal of a run is an event (lock)."""
        why = self._may_command()
        if why:
            # Never re-send a target from before: the pilot may have flown elsewhere.
            self._stream = None
            self._held_back_wall = self._clock.now()
            if not self._refused:
                self._refused = True
                self._events.append(f"setpoint not sent: {why}")
            return False
        self._refused = False
        return True

    def _setpoint_message(self) -> tuple[Any, ...] | None:
        """The latest setpoint's SET_POSITION_TARGET_LOCAL_NED arguments (under the lock)."""
        if self._stream is None:
            return None
        boot_ms = 0 if self._boot_s is None else int(self._boot_s * 1000.0)
        return (boot_ms & 0xFFFFFFFF, *self._target, *self._stream)

    def _setpoint_loop(self) -> None:
        """Stream the latest setpoint at ``setpoint_rate``; the planner's watchdog.

        A planner that has given no setpoint for ``planner_timeout`` while it may command
        (the time held back by a takeover, a lost link or a stale estimate does not count)
        has stopped: the copter goes to ``on_crash`` rather than hover on a dead target.
        """
        period = 1.0 / self.setpoint_rate_hz
        due = self._clock.now() + period
        # On a fixed schedule, so the stream keeps its rate however long each send takes;
        # a loop that fell more than a period behind starts again rather than bursting.
        while not self._clock.sleep(self._stop, due - self._clock.now()):
            due += period
            if self._clock.now() > due:
                due = self._clock.now() + period
            # The check and the send under the mode's lock: no copy can follow a hand-over's
            # mode command onto the link.
            if not self._mode_lock.acquire(blocking=False):
                continue  # a hand-over of the mode under way
            try:
                with self._lock:
                    if self._setpoint_wall is None or self._closed or not self._may_send():
                        continue  # nothing to stream yet, or not allowed now
                    silent = self._clock.now() - max(self._setpoint_wall, self._held_back_wall)
                    stalled = silent > self.planner_timeout_s
                    message = None if stalled else self._setpoint_message()
                if message is not None:
                    self._send("set_position_target_local_ned_send", *message)
            finally:
                self._mode_lock.release()
            if stalled and self._hand_over(self.on_crash, f"no setpoint from the planner for "
                                           f"{silent:.1f} s", retries=0, wait=False) == "":
                with self._lock:  # for cause(): the summary of a run that ends so says it
                    self._watchdog = (f"the watchdog left the copter in {self.on_crash} (no "
                                      f"setpoint from the planner for {silent:.1f} s)")

    def hold(self) -> None:
        """Hold where the drone is: a position target at its current estimate (if allowed)."""
        state = self.state()
        if state is not None:
            self.command(Setpoint(state.x_m, state.y_m, state.z_m))

    def resume(self) -> bool:
        """After a takeover: take the vehicle back, if the pilot has put it in GUIDED.

        Returns:
            Whether commanding resumed (False while the mode is anything but GUIDED).
        """
        with self._lock:
            if self._mode != GUIDED:
                return False
            if self._taken_over:
                self._taken_over = False
                self._handed_to = ""
                self._left_guided = None  # the mission has the copter again
                self._watchdog = ""
                self._events.append("resumed in GUIDED")
            return True

    def emergency(self, why: str) -> bool:
        """The run is ending on an error or a signal: leave the copter in ``on_crash``.

        Only while this computer still has it (armed, in GUIDED, not taken over, link up): a
        pilot who has taken over keeps the mode they chose. One try, its acknowledgement
        awaited; never raises.

        Returns:
            Whether the autopilot accepted the mode.
        """
        return self._hand_over(self.on_crash, why, retries=0) == ""

    def finish(self) -> str:
        """The run is over: if this computer still has the copter, leave it in ``on_crash``.

        A mission's end over the pad, or a run out of time: nobody will command the copter
        any more, and ArduCopter would hold the last GUIDED target until its battery
        failsafe. LOITER holds the same point and answers the pilot's sticks.
        """
        return self._hand_over(self.on_crash, "the run is over", retries=0)

    def abort(self) -> str:
        """The operator's abort: hand the copter to the mission's abort mode (RTL or LAND).

        Returns:
            "" once the autopilot has it, else why not (the pilot has it, a refusal).
        """
        return self._hand_over(self.abort_mode, "abort")

    def release(self) -> str:
        """The operator's manual: hand the copter to the pilot in the mission's manual mode.

        Until the pilot puts it back in GUIDED and :meth:`resume` is called, nothing is sent.

        Returns:
            "" once the autopilot is in that mode, else why not.
        """
        return self._hand_over(self.manual_mode, "manual")

    def _hand_over(self, mode: str, why: str, *, retries: int | None = None,
                   wait: bool = True) -> str:
        """Switch the autopilot to ``mode`` and stop commanding; "" or why it did not.

        Only while this computer has the copter: armed, in GUIDED, not taken over, the link
        up (from the launch's GUIDED on: a Ctrl-C during the take-off counts). One hand-over
        at a time (``wait=False``: none if one is under way); the change is confirmed by a
        heartbeat in ``mode``, as the launch's GUIDED is.
        """
        if not self._mode_lock.acquire(timeout=3.0 * self.command_timeout_s if wait else 0.0):
            return "a hand-over is under way"
        try:
            with self._lock:
                if self._closed:
                    return "the vehicle is closed"
                if self._link_lost_wall is not None:
                    if self._armed and self._mode == GUIDED and not self._taken_over:
                        self._events.append(f"{why}: could not leave it in {mode}: the link is "
                                            "lost (it holds its last target until the pilot "
                                            "or its failsafes act)")
                    return "the link is lost"
                if not self._armed:
                    return "the copter is not armed"
                if self._mode != GUIDED or self._taken_over:
                    return f"the copter is in {self._mode}: not ours to hand over"
                # A heartbeat in the new mode may come before the acknowledgement, or after
                # its last try: it is this computer's change, not the pilot's.
                self._handing_to, self._handing_until = mode, math.inf
            try:
                self._command(_MAV.MAV_CMD_DO_SET_MODE, f"mode {mode}",
                              _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_NUMBERS[mode],
                              retries=retries)
            except VehicleError as exc:
                with self._lock:
                    if not self._taken_over:  # no heartbeat showed the change either
                        self._events.append(f"{why}: could not leave it in {mode} ({exc}): "
                                            f"it is in {self._mode}")
                return str(exc)
            with self._lock:
                self._taken_over = True  # nothing more goes out: the copter is in mode's hands
                self._handed_to = mode
                self._takeoff = None
            try:
                self._wait(lambda: self._mode == mode, self.command_timeout_s, "")
                shown = ""
            except VehicleError:  # acknowledged: its heartbeat is late, or lost
                shown = f" (acknowledged; its heartbeats still show {self._mode})"
            with self._lock:
                self._events.append(f"{why}: left in {mode}{shown}")
            return ""
        finally:
            with self._lock:
                # A heartbeat of the change may still be on its way: ours for a while yet.
                self._handing_until = self._clock.now() + 2.0 * self.command_timeout_s
                self._held_back_wall = self._clock.now()  # the planner was held back meanwhile
            self._mode_lock.release()

    def operator_requests(self) -> list[Request]:
        """The operator commands ground stations have sent since the last call."""
        with self._lock:
            out, self._requests = self._requests, []
            return out

    def status(self, text: str, severity: str = "info") -> None:
        """Tell every ground station on the link with a STATUSTEXT.

        ``severity`` is ``info``, ``warning`` or ``error``; a text longer than 50 characters
        goes as MAVLink 2 chunks that ground stations join.
        """
        if self._link_lost_wall is not None:
            return  # nobody hears it
        level = {"info": _MAV.MAV_SEVERITY_INFO, "warning": _MAV.MAV_SEVERITY_WARNING,
                 "error": _MAV.MAV_SEVERITY_ERROR}[severity]
        data = text.encode("ascii", "replace")
        if not self._mavlink2():  # MAVLink 1: 50 characters, no chunks
            self._send("statustext_send", level, data[:50])
            return
        chunks = [data[i:i + 50] for i in range(0, max(len(data), 1), 50)]
        if len(chunks) > 1 and len(chunks[-1]) == 50:
            chunks.append(b"")  # the last chunk must be short: its end ends the text
        with self._lock:
            self._text_id = self._text_id % 65535 + 1 if len(chunks) > 1 else 0
            text_id = self._text_id
        for seq, chunk in enumerate(chunks):
            self._send("statustext_send", level, chunk, text_id, seq)

    def telemetry(self, values: Mapping[str, float]) -> None:
        """Send each value as a NAMED_VALUE_FLOAT (names of up to 10 characters)."""
        if self._link_lost_wall is not None:
            return  # nobody hears it
        boot_ms = int(self.time_s * 1000.0) & 0xFFFFFFFF
        for name, value in values.items():
            self._send("named_value_float_send", boot_ms, name.encode()[:10], float(value))

    def failure(self) -> str:
        """Why the flight cannot go on, or "": the run ends when this says something.

        A take-off that has not climbed within ``takeoff_timeout`` (the copter is then
        disarmed if it is still on the pad, else left in ``operator.on_crash``), a copter
        the autopilot disarmed during its take-off, or a link lost for ``link_lost_timeout``.
        Called by the run at every tick.
        """
        with self._lock:
            if self._failure:
                return self._failure
            self._check_link()
            lost = self._link_lost_wall
            if lost is not None and self._clock.now() - lost >= self.link_lost_timeout_s:
                self._failure = (f"the link was lost for {self.link_lost_timeout_s:g} s (no "
                                 "heartbeat): the copter is its pilot's and its failsafes'")
                self._takeoff = None
                return self._failure
            disarmed, t = self._disarmed, self._takeoff
            if disarmed is not None and disarmed[2] and not self._own_disarm:
                said = self._texts_near(disarmed[0])
                self._failure = ("the autopilot disarmed the copter during the take-off"
                                 + _quoted(said))
                return self._failure
            if t is None or self._clock.now() < t.deadline:
                return ""
            what = (f"the take-off did not climb to {t.altitude_m:.1f} m within "
                    f"{self.takeoff_timeout_s:g} s ({self._takeoff_state()})")
            on_pad = self._height_m() - t.base_m < _ON_PAD_M and not self._in_the_air()
            self._failure = what  # nothing goes out while it is dealt with
            self._takeoff = None
        if on_pad:
            outcome = self._disarm_on_pad()
        else:
            why = self._hand_over(self.on_crash, "the take-off failed", retries=0)
            outcome = f"left in {self.on_crash}" if not why else (
                f"not left in {self.on_crash}: {why}")
        with self._lock:
            self._failure = f"{what}; {outcome}"
            return self._failure

    def cause(self) -> str:
        """What took the copter from the mission, in a sentence with the autopilot's words.

        "" when nothing did. For the summary of a run that ended early: the watchdog that
        handed it to ``operator.on_crash`` when the planner's setpoints stopped, a failsafe or
        the pilot that took it out of GUIDED (and has it still), the autopilot disarming it, a
        failed take-off, the link lost.
        """
        with self._lock:
            if self._failure:
                return self._failure
            parts = [self._watchdog] if self._watchdog else []
            if self._left_guided is not None:
                at, mode = self._left_guided
                words = self._failsafe_texts(at)
                parts.append(f"the autopilot's failsafe took the copter to {mode}{_quoted(words)}"
                             if words else f"the pilot took the copter to {mode}")
            if self._disarmed is not None and not self._own_disarm:
                at, mode, during, height = self._disarmed
                where = ("during the take-off" if during
                         else f"on landing in {mode}" if mode in ("LAND", "RTL")
                         else "on the ground" if height < 0.5 else f"in the air at {height:.1f} m")
                parts.append(f"the autopilot disarmed it {where}{_quoted(self._texts_near(at))}")
            if self._link_lost_wall is not None:
                parts.append(f"the link is lost (no heartbeat for "
                             f"{self._clock.now() - self._link_lost_wall:.0f} s)")
            return "; then ".join(parts)

    def events(self) -> list[str]:
        """Mode changes, takeovers, link losses and returns, refusals, since the last call."""
        with self._lock:
            self._check_link()
            out, self._events = self._events, []
            return out

    def close(self) -> None:
        """Stop the threads and close the link (the autopilot keeps flying its last target)."""
        self._closed = True
        self._stop.set()
        for request in self.operator_requests():  # never taken: the run has ended
            if request.reply is not None:
                request.reply(False, "the run has ended")
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self._conn is not None:
            # A reader stuck in a reconnect holds _io: close the link anyway, after a second.
            got = self._io.acquire(timeout=1.0)
            try:
                with contextlib.suppress(Exception):  # whatever a dying link raises
                    self._conn.close()
            finally:
                if got:
                    self._io.release()
