"""The ground stations' side: their operator commands, and what they are told.

- **The operator.** Commands a ground station sends to this component
  (:data:`alligatr.operator.MAVLINK_COMMANDS`; the autopilot routes a COMMAND_LONG addressed
  to it) are queued for the run (:meth:`GroundStation.operator_requests`) and acknowledged
  once carried out; a ground station's retry of one still waiting is not queued twice, and
  one of a command answered already gets the same answer. Anything else is UNSUPPORTED.
- **What they are told.** :meth:`GroundStation.status` and :meth:`GroundStation.telemetry`
  tell every ground station on the link (STATUSTEXT, in MAVLink 2 chunks past 50
  characters; NAMED_VALUE_FLOAT), unless the link is lost.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pymavlink import mavutil

from alligatr.clock import SYSTEM, Clock
from alligatr.operator import Request, from_mavlink
from alligatr.vehicles.mavlink.link import Link

__all__ = ["GroundStation"]

_MAV = mavutil.mavlink


class GroundStation(Link):
    """Operator commands in, texts and values out, over :class:`Link` (see the module)."""

    def __init__(self, params: Mapping[str, Any], *, clock: Clock = SYSTEM) -> None:
        super().__init__(params, clock=clock)
        # Operator commands from ground stations, and those awaiting the run's answer.
        self._requests: list[Request] = []
        self._pending: set[tuple[int, int, int, str]] = set()
        self._answered: dict[tuple[int, int, int, str], tuple[bool, float]] = {}
        self._text_id = 0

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
        if self._control.link_lost_since is not None:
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
        if self._control.link_lost_since is not None:
            return  # nobody hears it
        boot_ms = int(self.time_s * 1000.0) & 0xFFFFFFFF
        for name, value in values.items():
            self._send("named_value_float_send", boot_ms, name.encode()[:10], float(value))
