"""What the simulated autopilot is sent: commands, modes, targets; acknowledgements, texts.

Every COMMAND_LONG and COMMAND_INT is acknowledged at once; the STATUSTEXTs it causes are
queued and go out after the acknowledgement, as ArduCopter's text queue sends them. SET_MODE
(the message) and SET_POSITION_TARGET_LOCAL_NED get no acknowledgement. What a command does is
:class:`~alligatr.sim.arducopter.ArduCopter`'s to decide.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

# MAVLink 2's dialect module, directly (see alligatr.sim.autopilot.routing).
from pymavlink.dialects.v20 import (
    ardupilotmega as mavlink2,
)

from alligatr.sim import arducopter
from alligatr.sim.arducopter import MODES
from alligatr.sim.autopilot.parameters import Parameters
from alligatr.sim.autopilot.streams import Streams

# SET_POSITION_TARGET_LOCAL_NED type_mask groups: one ignored axis ignores the whole vector.
_MASK_POSITION = 0b000000000111
_MASK_VELOCITY = 0b000000111000
_MASK_ACCEL = 0b000111000000
_MASK_FORCE_SET = 0b001000000000
_MASK_YAW = 0b010000000000

_MODE_COMMANDS: Mapping[int, str] = {
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL",
    mavlink2.MAV_CMD_NAV_LAND: "LAND",
    mavlink2.MAV_CMD_NAV_LOITER_UNLIM: "LOITER",
}
_TARGET_FRAMES = frozenset({mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED,
                            mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED})


class Commands(Streams, Parameters):
    """The handlers of what arrives, and the acknowledgements and texts they send."""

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
                self._handle_param_list()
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


def _as_int(value: float) -> int:
    """A command parameter as an integer; -1 (no mode, no message) when it is not finite."""
    return int(value) if math.isfinite(value) else -1
