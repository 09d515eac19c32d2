"""The link to the autopilot: the connection, the reader thread, the I/O lock and sending.

:class:`Link` is the layer the rest of the MAVLink vehicle stands on: it opens the link
(any pymavlink opens: ``/dev/ttyTHS1:57600``, ``udpin:0.0.0.0:14550``,
``tcp:127.0.0.1:5760``), reads it in one thread and writes it from any.

- **State.** The reader thread keeps the latest of each message with the autopilot's
  ``time_boot_ms`` (an older one that overtakes a newer on the link is ignored), the
  acknowledgements, the status texts and the parameter values;
  :meth:`~alligatr.vehicles.mavlink.MavlinkVehicle.state` builds the
  :class:`~alligatr.api.VehicleState` from them, with each source's age. The run's clock
  (:attr:`Link.time_s`) is the autopilot's own time, not the companion's: phase timers stay
  right when a simulator runs faster than real time.
- **The autopilot's own.** Only the autopilot's heartbeats count (the first whose autopilot
  field is not MAV_AUTOPILOT_INVALID names it), and a heartbeat delivered after a newer one
  (by its sequence number) is dropped, so a stale heartbeat is never read as a switch.
- **One I/O lock.** Every read and write of the link goes under one lock, never held while
  waiting, and never more than a fifth of a second for a sender: a link that is down drops
  the message instead of holding up the run's loop.
- **Time.** Every timeout and rate is measured on a :class:`~alligatr.clock.Clock` the vehicle
  is handed (the machine's monotonic clock by default; tests hand in a
  :class:`~alligatr.clock.ManualClock`); only the pacing of socket reads is real time.
"""

from __future__ import annotations

import contextlib
import logging
import math
import select
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from pymavlink import mavutil

from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.vehicles.mavlink.control import ControlState

__all__ = ["MODE_NAMES", "MODE_NUMBERS", "Link", "serial_device"]

_MAV = mavutil.mavlink

#: ArduCopter's flight modes by number (pymavlink's table), and numbers by name.
MODE_NAMES: Mapping[int, str] = dict(mavutil.mode_mapping_acm)
MODE_NUMBERS: Mapping[str, int] = {name: number for number, name in MODE_NAMES.items()}

_SEQ_FRESH_S = 0.5  # the autopilot's messages come far more often than this while it talks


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


class Link:
    """The link to the autopilot, and what its reader keeps (see the module).

    The base of :class:`~alligatr.vehicles.mavlink.MavlinkVehicle`: its other layers read
    what the reader keeps under :attr:`_lock` (a condition the reader notifies with every
    message) and send with :meth:`_send`.

    Args:
        params: The vehicle's parameters, SI units (see its schema).
        clock: What every timeout is measured on.
    """

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        self._clock = clock
        self.url = str(params["connect"])
        self.baud = int(params.get("baud", 57600))
        self.system_id = int(params.get("system_id", 1))
        self.component_id = int(params.get("component_id", 191))
        self.link_timeout_s = float(params.get("link_timeout", 3.0))
        self.link_lost_timeout_s = float(params.get("link_lost_timeout", 60.0))
        self._conn: Any = None
        # Every read and write of the link goes under _io (never held while waiting): pymavlink
        # connections are not thread-safe, and a reconnecting one must not be entered twice.
        self._io = threading.Lock()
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
        self._params: dict[str, float] = {}
        self._newest_heartbeat: int | None = None  # the latest heartbeat's number
        self._newest_seq: tuple[int, float] | None = None  # the newest message's, and when
        # Every STATUSTEXT (the clock's time, severity, text): the words around an incident.
        self._all_texts: list[tuple[float, int, str]] = []
        # What the run is told (under _lock): mode changes, takeovers, refusals ...
        self._events: list[str] = []
        # Who has the copter, and the link's loss among what keeps the mission off it: every
        # layer reads it under _lock, and changes it only by its transitions.
        self._control = ControlState(self._lock)

    def _open(self) -> None:
        """Open the link and start its reader.

        Raises:
            VehicleError: The link cannot be opened (what the OS says).
        """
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

    def _close_link(self) -> None:
        """Close the link (after the threads have been told to stop)."""
        if self._conn is not None:
            # A reader stuck in a reconnect holds _io: close the link anyway, after a second.
            got = self._io.acquire(timeout=1.0)
            try:
                with contextlib.suppress(Exception):  # whatever a dying link raises
                    self._conn.close()
            finally:
                if got:
                    self._io.release()

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _wait(self, done: Callable[[], bool], timeout_s: float, failure: str) -> None:
        deadline = self._clock.now() + timeout_s
        with self._lock:
            while not done():
                left = deadline - self._clock.now()
                if left <= 0.0:
                    raise VehicleError(failure)
                self._clock.wait(self._lock, min(left, 0.1))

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

    def _mavlink2(self) -> bool:
        return getattr(self._conn, "WIRE_PROTOCOL_VERSION", "2.0") != "1.0"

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
        self._took(kind)

    def _autopilot_s(self, now: float) -> float:
        """The autopilot's time at the clock's ``now`` (call under the lock).

        Its latest ``time_boot_ms`` run on since, or ``now`` before it sent one.
        """
        if self._boot_s is None:
            return now
        return self._boot_s + (now - self._boot_wall)

    @property
    def time_s(self) -> float:
        """The autopilot's clock: its latest ``time_boot_ms``, run on by the wall clock since."""
        with self._lock:
            if self._boot_s is None:
                return 0.0
            return self._autopilot_s(self._clock.now())

    def _check_link(self) -> None:
        """Whether the link is lost, told to the run (call under the lock)."""
        told = self._control.check_link(self._clock.now(), self._heartbeat_wall,
                                        self.link_timeout_s, self.link_lost_timeout_s)
        if told:
            self._events.append(told)

    # -- what the other layers do with the messages -----------------------------------------

    def _take_heartbeat(self, msg: Any, now: float) -> None:
        """The autopilot's heartbeat, read at ``now`` (called by the reader under the lock)."""
        raise NotImplementedError

    def _operator_command(self, msg: Any) -> None:
        """A COMMAND_LONG to this computer (called by the reader, not under the lock)."""
        raise NotImplementedError

    def _took(self, kind: str) -> None:
        """A message of ``kind`` was kept as the latest (called by the reader under the lock)."""
