"""Commands to the autopilot, acknowledged: COMMAND_LONG, the streams, the parameters.

- **Acknowledged, with bounded retries.** Every command waits for its COMMAND_ACK
  (``command_timeout``, up to ``retries`` more tries); a refusal raises
  :class:`~alligatr.errors.VehicleError` with the autopilot's result and the STATUSTEXT it
  sent after it ("Arm: Need Position Estimate"). A mode is confirmed by a heartbeat that
  shows it (an acknowledgement can come before the mode has changed).
- **Streams.** ArduCopter streams almost nothing until asked: MAV_CMD_SET_MESSAGE_INTERVAL
  asks for LOCAL_POSITION_NED and ATTITUDE at ``rate``, GLOBAL_POSITION_INT and SYS_STATUS
  at 2 Hz, and HEARTBEAT (the mode) at 5 Hz where the autopilot allows it, and
  EXTENDED_SYS_STATE and EKF_STATUS_REPORT where it has them. A stream that sends nothing
  for a while is asked for again (ArduCopter forgets an interval asked for while it starts).
- **The heartbeat.** This computer's own HEARTBEAT goes out at 1 Hz as an onboard controller
  (``MAV_TYPE_ONBOARD_CONTROLLER``, component 191 by default).
- **Parameters** are read with PARAM_REQUEST_READ (:mod:`alligatr.vehicles.preflight` says
  which and how many at a time), their PARAM_VALUEs kept by the reader.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Iterable, Mapping
from typing import Any

from pymavlink import mavutil

from alligatr.clock import SYSTEM, Clock
from alligatr.errors import VehicleError
from alligatr.vehicles.mavlink.link import MODE_NUMBERS, Link

__all__ = ["Commands", "Refused"]

_MAV = mavutil.mavlink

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
_STREAM_CHECK_S = 2.0  # a stream asked for that sends nothing this long is asked for again
_REASON_WAIT_S = 1.0  # ArduCopter queues a refusal's texts behind its acknowledgement


class Refused(VehicleError):
    """A command the autopilot refused, with the reasons it gave (its STATUSTEXTs)."""

    def __init__(self, message: str, reasons: list[str]) -> None:
        super().__init__(message)
        self.reasons = reasons


def _result_name(result: int) -> str:
    entry = _MAV.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"result {result}"


class Commands(Link):
    """The vehicle's commands to the autopilot, over :class:`Link` (see the module)."""

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        super().__init__(params, clock=clock)
        self.command_timeout_s = float(params.get("command_timeout", 1.5))
        self.retries = int(params.get("retries", 2))
        self.rate_hz = float(params.get("rate", 10.0))
        self._optional_streams: set[str] = set()  # the optional streams the autopilot took
        self._asked: dict[str, tuple[int, float]] = {}  # stream: message id, interval (us)
        self._asked_again: dict[str, float] = {}  # stream: when it was last asked for (again)
        self._streams_set = False  # connect() has asked for every stream

    def _ask_streams(self) -> None:
        """Ask for every stream the vehicle reads (see the module), each acknowledged.

        Raises:
            VehicleError: The autopilot refuses one it must send, or does not acknowledge it.
        """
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

    def _read_parameters(self, names: Iterable[str]) -> dict[str, float | None]:
        """The autopilot's parameters ``names``, by name (None for one it did not answer)."""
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

        return preflight.read_parameters(send, wait_value, names,
                                         timeout_s=self.command_timeout_s, retries=self.retries)

    def _set_mode(self, name: str) -> None:
        number = MODE_NUMBERS[name]
        self._command(_MAV.MAV_CMD_DO_SET_MODE, f"mode {name}",
                      _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        # The acknowledgement may come before the first heartbeat in the new mode: only a
        # heartbeat that shows it confirms the change.
        self._wait(lambda: self._mode == name, self.command_timeout_s * (self.retries + 1),
                   f"the autopilot acknowledged mode {name} but its heartbeats still show "
                   f"{self._mode}")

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

    def _heartbeat_loop(self) -> None:
        while True:
            self._send("heartbeat_send", _MAV.MAV_TYPE_ONBOARD_CONTROLLER,
                       _MAV.MAV_AUTOPILOT_INVALID, 0, 0, _MAV.MAV_STATE_ACTIVE)
            self._ask_again()
            if self._clock.sleep(self._stop, 1.0):
                return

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
                self._clock.wait_for(self._lock, lambda: self._control.closed, 0.05)
                reasons = self._reasons_since(sent)
            why = f" ({'; '.join(reasons)})" if reasons else " (it gave no reason)"
            raise Refused(f"{what} refused by the autopilot: {_result_name(result)}{why}",
                           reasons)
        raise VehicleError(f"{what}: no acknowledgement from the autopilot after "
                           f"{tries} tries of {self.command_timeout_s:g} s")

    def _reasons_since(self, sent: float) -> list[str]:
        """The warnings the autopilot sent since ``sent``, each once (call under the lock)."""
        return list(dict.fromkeys(text for at, text in self._texts if at >= sent))
