"""Scripted MAVLink clients that exercise one ArduCopter behaviour each.

    python tests/sitl/probes.py NAME [--connect URL] [--wall-timeout S]

Each probe connects as a companion computer (system 1, component 191, as alligatr's mavlink
vehicle does), drives the autopilot through one scenario and prints JSON lines: one per event
(``{"ev": "ack", "t": 41250, ...}``; ``t`` is the autopilot's own ``time_boot_ms``, the last
one it reported, or null before any) and a last line ``{"ev": "outcome", ...}`` with what was
observed. The same probe runs against ArduPilot's SITL and against alligatr's simulated
autopilot (``alligatr-fsm autopilot``); tests/sitl/ compares the outcomes.

Every timing is taken from the autopilot's ``time_boot_ms`` (ATTITUDE, streamed at 20 Hz as
the clock), never from the wall clock, so a loaded machine or a ``--speedup`` changes nothing.
Waits are on conditions (the pre-arm bit, a position estimate), never fixed delays, with a
wall-clock limit (``--wall-timeout``) that ends the probe with ``"error"`` in the outcome.

Probes (``python tests/sitl/probes.py --list``):

streams        only HEARTBEAT (and texts) until SET_MESSAGE_INTERVAL asks for more
arm_early      arming at once after boot: FAILED, then "Arm: ..." texts, after the ACK
prearm         SYS_STATUS's pre-arm health bit, and arming in GUIDED once it is set
flight         NAV_TAKEOFF in GUIDED, LOITER and GUIDED in flight, then LAND and disarm
old_launch     position targets right after NAV_TAKEOFF's ACK: stays on the pad
unknown_ids    REQUEST_MESSAGE and SET_MESSAGE_INTERVAL of a message id that does not exist
interval_zero  SET_MESSAGE_INTERVAL 0 for ATTITUDE after streaming it at 10 Hz
unknown_mode   MAV_CMD_DO_SET_MODE to mode 99
rtl_on_ground  RTL entered armed on the pad
interval_before_heartbeat  SET_MESSAGE_INTERVAL sent before the first HEARTBEAT
guided_at_boot GUIDED set at the first HEARTBEAT, while the autopilot boots
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # both autopilots speak MAVLink 2

from pymavlink import mavutil  # noqa: TID251 (a test client speaks MAVLink)

M: Any = mavutil.mavlink

AP_SYSTEM, AP_COMPONENT = 1, 1
OUR_SYSTEM, OUR_COMPONENT = 1, 191
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
GUIDED, LOITER, RTL, LAND = 4, 5, 6, 9
UNKNOWN_MODE = 99
UNKNOWN_MESSAGE_ID = 9999  # no such MAVLink message
SAFETY_ARMED = 128
POSITION_ONLY = 0b110111111000  # SET_POSITION_TARGET_LOCAL_NED: x, y, z only (3576)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
CLOCK_HZ = 20.0  # ATTITUDE, the probe's clock
TAKEOFF_ALT_M = 10.0


class ProbeError(Exception):
    """The autopilot did not do what the probe needs to go on (a refusal, a timeout)."""


class Probe:
    """A companion's link to the autopilot, with the state the probes read."""

    def __init__(self, url: str, wall_timeout_s: float) -> None:
        self.t0 = time.monotonic()
        self.wall_deadline = self.t0 + wall_timeout_s
        self.t_ms: int | None = None  # the autopilot's time_boot_ms, the latest reported
        self.armed: bool | None = None
        self.mode: int | None = None
        self.landed_state: int | None = None
        self.alt_m: float | None = None  # above the EKF origin (-LOCAL_POSITION_NED.z)
        self.prearm_healthy: bool | None = None
        self.heartbeats = 0
        self.texts: list[tuple[int | None, int, str]] = []  # (t, severity, text)
        self.acks: list[tuple[int | None, int, int]] = []  # (t, command, result)
        self.counts: dict[str, int] = {}
        self.received: list[tuple[int | None, str]] = []  # (t, type), everything, in order
        self.positions: list[tuple[int, float, float]] = []  # (t, alt, climb rate)
        self.want_mode: int | None = None  # while disarmed, set again whenever it changes
        self.reversions: list[list[Any]] = []  # [t, mode] when want_mode was left
        self._target: tuple[float, float, float] | None = None
        self._last_target_ms: int | None = None
        self.link = self._connect(url)

    # -- the link -------------------------------------------------------------------------

    def _connect(self, url: str) -> Any:
        while True:
            try:
                link = mavutil.mavlink_connection(url, source_system=OUR_SYSTEM,
                                                  source_component=OUR_COMPONENT,
                                                  autoreconnect=False)
                break
            except OSError as exc:
                if time.monotonic() > self.wall_deadline:
                    raise ProbeError(f"cannot connect to {url}: {exc}") from exc
                time.sleep(0.2)
        self.emit("connected", url=url)
        return link

    def emit(self, ev: str, **fields: Any) -> None:
        wall = round(time.monotonic() - self.t0, 3)
        print(json.dumps({"ev": ev, "t": self.t_ms, "wall": wall, **fields}), flush=True)

    def heartbeat(self) -> None:
        self.link.mav.heartbeat_send(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                     0, 0, M.MAV_STATE_ACTIVE)

    def pump(self, timeout_s: float = 0.05) -> Any | None:
        """Receive one message from the autopilot (None after ``timeout_s``) and note it."""
        if time.monotonic() > self.wall_deadline:
            raise ProbeError("out of wall-clock time")
        msg = self.link.recv_match(blocking=True, timeout=timeout_s)
        if msg is None:
            return None
        kind = msg.get_type()
        if kind == "BAD_DATA" or (msg.get_srcSystem(), msg.get_srcComponent()) != (
                AP_SYSTEM, AP_COMPONENT):
            return None
        t = getattr(msg, "time_boot_ms", None)
        if isinstance(t, int) and (self.t_ms is None or t > self.t_ms):
            self.t_ms = t
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.received.append((self.t_ms, kind))
        if kind == "HEARTBEAT":
            self.heartbeats += 1
            self.heartbeat()  # a companion beats back, at the autopilot's 1 Hz
            armed = bool(msg.base_mode & SAFETY_ARMED)
            if armed != self.armed or msg.custom_mode != self.mode:
                self.emit("heartbeat", armed=armed, mode=msg.custom_mode,
                          system_status=msg.system_status)
            self.armed, self.mode = armed, msg.custom_mode
            if self.want_mode is not None and not armed and msg.custom_mode != self.want_mode:
                self.reversions.append([self.t_ms, msg.custom_mode])
                self.emit("mode_left", mode=msg.custom_mode, want=self.want_mode)
                self.link.mav.command_long_send(  # again; its ACK is read as any other
                    AP_SYSTEM, AP_COMPONENT, M.MAV_CMD_DO_SET_MODE, 0,
                    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.want_mode, 0, 0, 0, 0, 0)
        elif kind == "STATUSTEXT":
            self.texts.append((self.t_ms, msg.severity, msg.text))
            self.emit("text", severity=msg.severity, text=msg.text)
        elif kind == "COMMAND_ACK":
            self.acks.append((self.t_ms, msg.command, msg.result))
            self.emit("ack", command=msg.command, result=msg.result)
        elif kind == "SYS_STATUS":
            healthy = bool(msg.onboard_control_sensors_health & PREARM)
            if healthy != self.prearm_healthy:
                self.emit("prearm", healthy=healthy,
                          present=bool(msg.onboard_control_sensors_present & PREARM),
                          enabled=bool(msg.onboard_control_sensors_enabled & PREARM))
            self.prearm_healthy = healthy
        elif kind == "EXTENDED_SYS_STATE":
            if msg.landed_state != self.landed_state:
                self.emit("landed_state", state=msg.landed_state, alt=self._alt())
            self.landed_state = msg.landed_state
        elif kind == "LOCAL_POSITION_NED":
            if self.alt_m is None:
                self.emit("first_local_position")
            self.alt_m = -float(msg.z)
            self.positions.append((msg.time_boot_ms, self.alt_m, -float(msg.vz)))
        elif kind == "ATTITUDE":
            self._send_target()
        return msg

    def _alt(self) -> float | None:
        return None if self.alt_m is None else round(self.alt_m, 2)

    def _send_target(self) -> None:
        """Stream the position target (if any) at 10 Hz of the autopilot's time."""
        if self._target is None or self.t_ms is None:
            return
        if self._last_target_ms is not None and self.t_ms - self._last_target_ms < 100:
            return
        self._last_target_ms = self.t_ms
        north, east, down = self._target
        self.link.mav.set_position_target_local_ned_send(
            0, AP_SYSTEM, AP_COMPONENT, M.MAV_FRAME_LOCAL_NED, POSITION_ONLY,
            north, east, down, 0, 0, 0, 0, 0, 0, 0, 0)

    def stream_targets(self, north: float, east: float, down: float) -> None:
        self._target = (north, east, down)
        self._last_target_ms = None
        self._send_target()

    # -- waiting --------------------------------------------------------------------------

    def wait(self, done: Callable[[], bool], sim_s: float, what: str) -> None:
        """Pump until ``done()``; ProbeError after ``sim_s`` of the autopilot's time."""
        start = self.t_ms
        while not done():
            self.pump()
            if self.t_ms is not None and start is None:
                start = self.t_ms
            if start is not None and self.t_ms is not None and self.t_ms - start > sim_s * 1e3:
                raise ProbeError(f"{what}: not within {sim_s:g} s")

    def run_for(self, sim_s: float) -> None:
        """Pump for ``sim_s`` of the autopilot's time (the clock must be streaming)."""
        start = self.t_ms
        while start is None:
            self.pump()
            start = self.t_ms
        while self.t_ms is not None and self.t_ms - start < sim_s * 1e3:
            self.pump()

    def run_heartbeats(self, n: int) -> None:
        """Pump until ``n`` more autopilot heartbeats (about ``n`` s without a clock)."""
        until = self.heartbeats + n
        while self.heartbeats < until:
            self.pump()

    def command(self, command: int, *params: float, sim_s: float = 3.0) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the result."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        seen = len(self.acks)
        self.emit("command", command=command, params=p)
        self.link.mav.command_long_send(AP_SYSTEM, AP_COMPONENT, command, 0, *p)
        beats = self.heartbeats
        while True:
            for _, cmd, result in self.acks[seen:]:
                if cmd == command:
                    return result
            self.pump()
            if self.heartbeats - beats > sim_s + 1:
                raise ProbeError(f"no COMMAND_ACK for command {command}")

    def interval(self, message_id: int, hz: float) -> int:
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / hz)

    def set_mode(self, mode: int) -> int:
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def arm(self) -> int:
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def takeoff(self, alt_m: float) -> int:
        return self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m)

    def start_clock(self, *extra: tuple[int, float]) -> None:
        """Stream ATTITUDE (the clock) and the telemetry a probe reads.

        Asked for after the first heartbeat: SITL acknowledges requests made before it but
        forgets them as it finishes booting (the probe ``interval_before_heartbeat``).
        """
        self.wait(lambda: self.heartbeats > 0, 10.0, "a heartbeat")
        for message_id, hz in ((M.MAVLINK_MSG_ID_ATTITUDE, CLOCK_HZ), *extra):
            result = self.interval(message_id, hz)
            if result != ACCEPTED:
                raise ProbeError(f"SET_MESSAGE_INTERVAL {message_id}: result {result}")
        beats = self.heartbeats
        while self.t_ms is None:
            self.pump()
            if self.heartbeats - beats > 5:
                raise ProbeError("no ATTITUDE within 5 heartbeats of asking for it")

    def start_telemetry(self) -> None:
        self.start_clock((M.MAVLINK_MSG_ID_SYS_STATUS, 4.0),
                         (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0),
                         (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10.0))

    def ready_to_arm(self, sim_s: float = 120.0) -> None:
        """Wait for a position estimate, then GUIDED, then the pre-arm bit.

        GUIDED only once the position is streamed, long after boot: SITL puts a mode set while
        it boots back to STABILIZE (the probe ``guided_at_boot``).
        """
        self.wait(lambda: self.alt_m is not None, sim_s, "a position estimate")
        if self.set_mode(GUIDED) != ACCEPTED:
            raise ProbeError("GUIDED refused while disarmed")
        self.wait(lambda: self.mode == GUIDED and bool(self.prearm_healthy), 10.0,
                  "GUIDED with the pre-arm checks passing")

    def arm_in_guided(self, sim_s: float = 30.0) -> int:
        """Arm (once the checks pass), trying again every 2 s; the time of the ACCEPTED."""
        start = self.t_ms or 0
        while True:
            if self.arm() == ACCEPTED:
                at = self.t_ms
                assert at is not None
                self.wait(lambda: bool(self.armed), 3.0, "a heartbeat saying armed")
                return at
            if (self.t_ms or 0) - start > sim_s * 1e3:
                raise ProbeError("arming refused")
            self.run_for(2.0)

    # -- reading --------------------------------------------------------------------------

    def texts_since(self, t_ms: int | None, index: int = 0) -> list[list[Any]]:
        return [[sev, text] for t, sev, text in self.texts[index:]
                if t_ms is None or (t is not None and t >= t_ms)]

    def text_time(self, text: str, after_ms: int = 0) -> int | None:
        for t, _, got in self.texts:
            if got == text and t is not None and t >= after_ms:
                return t
        return None


# -- the probes -----------------------------------------------------------------------------


def probe_streams(p: Probe) -> dict[str, Any]:
    """(a) Only HEARTBEAT (and texts) before SET_MESSAGE_INTERVAL; then what was asked for."""
    p.heartbeat()
    p.run_heartbeats(6)
    before = dict(p.counts)
    n_before = len(p.received)
    result = p.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10.0)
    p.run_heartbeats(4)
    after = [(t, k) for t, k in p.received[n_before:]]
    attitude_t = [t for t, k in after if k == "ATTITUDE" and t is not None]
    beats_t = [t for t, k in after if k == "HEARTBEAT" and t is not None]
    return {
        "types_before": sorted(before),
        "counts_before": before,
        "ack": result,
        "types_after": sorted({k for _, k in after}),
        "attitude_hz": _rate(attitude_t),
        "heartbeat_hz": _rate(beats_t),
    }


def _armed_in_guided(p: Probe) -> int:
    """Say hello, stream the telemetry, wait for the pre-arm checks, arm in GUIDED; when."""
    p.heartbeat()
    p.start_telemetry()
    p.ready_to_arm()
    return p.arm_in_guided()


def _until_disarmed(p: Probe) -> tuple[set[Any], float]:
    """Wait for the auto-disarm: the landed states seen meanwhile, and the highest altitude."""
    states = {p.landed_state}
    max_alt = p.alt_m or 0.0

    def disarmed() -> bool:
        nonlocal max_alt
        states.add(p.landed_state)
        max_alt = max(max_alt, p.alt_m or 0.0)
        return p.armed is False

    p.wait(disarmed, 30.0, "the auto-disarm")
    return states, max_alt


def probe_arm_early(p: Probe) -> dict[str, Any]:
    """(b) Arm at once after boot, then once a heartbeat until the autopilot is initialised."""
    p.heartbeat()
    p.run_heartbeats(1)
    attempts = []
    for _ in range(10):
        attempt = _arm_and_listen(p, 1)
        attempts.append(attempt)
        initialising = any("not initialised" in text for _, text in attempt["arm_texts"])
        if attempt["ack"] == ACCEPTED or not initialising:
            break
    if p.armed:
        p.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    return {**attempts[-1], "attempts": attempts, "armed": p.armed}


def _arm_and_listen(p: Probe, heartbeats: int) -> dict[str, Any]:
    """Arm, listen for some heartbeats: the result, the texts, their order to the ACK."""
    start, first_text = len(p.received), len(p.texts)
    result = p.arm()
    p.run_heartbeats(heartbeats)
    order = [kind for _, kind in p.received[start:]]
    texts = [[sev, text] for _, sev, text in p.texts[first_text:]]
    ack_at = order.index("COMMAND_ACK") if "COMMAND_ACK" in order else None
    positions = [i for i, kind in enumerate(order) if kind == "STATUSTEXT"]
    placed = list(zip(positions, texts, strict=True))  # (where it came in, [severity, text])
    arm_positions = [i for i, (_, text) in placed if text.startswith("Arm: ")]
    arm_texts = [t for t in texts if t[1].startswith("Arm: ")]
    before_ack = [t for i, t in placed  # refusal texts only: boot texts come when they come
                  if ack_at is not None and i < ack_at and t[1].startswith(("Arm: ", "PreArm: "))]
    return {
        "ack": result,
        "arm_texts": arm_texts,
        "arm_text_severities": sorted({sev for sev, _ in arm_texts}),
        "arm_texts_after_ack": bool(arm_positions) and ack_at is not None
        and min(arm_positions) > ack_at,
        "texts_before_ack": before_ack,
    }


def probe_prearm(p: Probe) -> dict[str, Any]:
    """(c) The pre-arm health bit: clear at boot, set once the checks pass; arming in GUIDED."""
    p.heartbeat()
    p.wait(lambda: p.heartbeats > 0, 10.0, "a heartbeat")
    if p.set_mode(GUIDED) != ACCEPTED:  # the checks then include a position estimate
        raise ProbeError("GUIDED refused while disarmed")
    p.want_mode = GUIDED  # SITL leaves it as it finishes booting: set it again
    p.start_clock((M.MAVLINK_MSG_ID_SYS_STATUS, 4.0),
                  (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10.0))
    p.wait(lambda: p.prearm_healthy is not None, 5.0, "SYS_STATUS")
    initially = p.prearm_healthy
    attempts: list[list[Any]] = []  # [t, result, bit as last reported, position streamed]
    refusal_texts: list[list[Any]] = []
    transitions: list[list[Any]] = [[p.t_ms, initially]]
    next_try = p.t_ms or 0
    start = p.t_ms or 0
    armed_at: int | None = None
    healthy_while_armed = None

    def note() -> None:
        if p.prearm_healthy != transitions[-1][1]:
            transitions.append([p.t_ms, p.prearm_healthy])

    # Try to arm every 5 s until it is accepted; and as soon as the bit is set.
    while armed_at is None:
        p.pump()
        note()
        if p.mode != GUIDED:
            continue
        # every 5 s while there is no position; once there is one, when the bit says so
        # (not before: the checks run at 1 Hz, an arming runs them at once)
        due = (p.t_ms or 0) >= next_try
        newly_set = not attempts or not attempts[-1][2]
        if (due and p.alt_m is None) or (p.prearm_healthy and (newly_set or due)):
            n = len(p.texts)
            bit, position = p.prearm_healthy, p.alt_m is not None
            result = p.arm()
            attempts.append([p.t_ms, result, bit, position, p.mode])
            if result == ACCEPTED:
                armed_at = p.t_ms
            p.run_for(0.5)
            note()
            if result != ACCEPTED:
                refusal_texts = p.texts_since(None, n)
            next_try = (p.t_ms or 0) + 5000
        if (p.t_ms or 0) - start > 120_000:
            raise ProbeError("arming never accepted")
    p.want_mode = None
    p.run_for(0.5)
    healthy_while_armed = p.prearm_healthy
    mode_when_armed = p.mode
    disarm = p.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    p.wait(lambda: bool(p.prearm_healthy), 10.0, "the pre-arm bit")
    note()
    p.wait(lambda: p.alt_m is not None, 60.0, "LOCAL_POSITION_NED")
    healthy_at = next(t for t, h in transitions if h)
    position_at = p.positions[0][0]
    accepted = attempts[-1]
    return {
        "initially_healthy": initially,
        "transitions": transitions,
        "healthy_at_ms": healthy_at,
        "attempts": attempts,
        "refused_while_clear": sorted({r for _, r, bit, _, _ in attempts[:-1] if not bit}),
        "mode_when_armed": mode_when_armed,
        "mode_reversions": p.reversions,
        "last_refusal_texts": refusal_texts,
        "armed_at_ms": armed_at,
        "bit_when_armed": accepted[2],
        "bit_set_within_1s_of_arming": healthy_at <= armed_at + 1000,
        "position_when_armed": accepted[3],
        "healthy_while_armed": healthy_while_armed,
        "disarm_ack": disarm,
        "first_local_position_ms": position_at,
        "bit_set_before_position": healthy_at < position_at,
        "armed_before_position": armed_at < position_at,
        "origin_set_ms": p.text_time("EKF3 IMU0 origin set"),
        "using_gps_ms": p.text_time("EKF3 IMU0 is using GPS"),
    }


def probe_flight(p: Probe) -> dict[str, Any]:
    """(d) NAV_TAKEOFF in GUIDED; (i) LOITER and GUIDED in flight; (j) LAND and disarm."""
    armed_at = _armed_in_guided(p)
    takeoff_ack = p.takeoff(TAKEOFF_ALT_M)
    takeoff_at = p.t_ms
    states: list[list[Any]] = [[p.t_ms, p.landed_state, p._alt()]]

    def note_state() -> bool:
        if p.landed_state != states[-1][1]:
            states.append([p.t_ms, p.landed_state, p._alt()])
        return p.landed_state == IN_AIR

    p.wait(note_state, 40.0, "IN_AIR after NAV_TAKEOFF")
    in_air_alt = p.alt_m
    p.run_for(2.0)
    hover_alt = p.alt_m

    modes = {}
    for name, mode, hold_s in (("LOITER", LOITER, 1.0), ("GUIDED", GUIDED, 3.0)):
        n_texts = len(p.texts)
        alt0 = p.alt_m
        result = p.set_mode(mode)
        at = p.t_ms
        p.run_for(hold_s)
        modes[name] = {"ack": result, "texts": p.texts_since(None, n_texts),
                       "heartbeat_mode": p.mode, "armed": p.armed,
                       "alt_change_m": _round(_sub(p.alt_m, alt0)), "at_ms": at,
                       "landed_state": p.landed_state}

    land_alt = p.alt_m
    land_ack = p.set_mode(LAND)
    land_at = p.t_ms or 0
    land_states: list[list[Any]] = [[p.t_ms, p.landed_state, p._alt()]]

    def landed() -> bool:
        if p.landed_state != land_states[-1][1]:
            land_states.append([p.t_ms, p.landed_state, p._alt()])
        return p.armed is False

    p.wait(landed, 60.0, "disarmed after LAND")
    disarmed_at = p.t_ms
    p.run_for(1.0)
    descent = [(t, a, v) for t, a, v in p.positions if t >= land_at]
    ground = descent[-1][1] if descent else None
    touchdown = _touchdown(descent)
    disarm_text_at = p.text_time("Disarming motors", land_at)
    on_ground_at = next((t for t, s, _ in land_states if s == ON_GROUND), None)
    return {
        "armed_at_ms": armed_at,
        "takeoff_ack": takeoff_ack,
        "takeoff_at_ms": takeoff_at,
        "takeoff_states": [s for _, s, _ in states],
        "takeoff_state_after_arming_s": _seconds(
            armed_at, next((t for t, s, _ in states if s == TAKEOFF), None)),
        "climb_s": _climb_s(states),
        "takeoff_state_log": states,
        "in_air_alt_m": _round(in_air_alt),
        "hover_alt_m": _round(hover_alt),
        "modes": modes,
        "land_ack": land_ack,
        "land_from_m": _round(land_alt),
        "land_states": [s for _, s, _ in land_states],
        "land_state_log": land_states,
        "descent_rate_mps": _descent_rate(descent),
        "ground_alt_m": _round(ground),
        "touchdown_ms": touchdown,
        "on_ground_ms": on_ground_at,
        "disarm_text_ms": disarm_text_at,
        "disarmed_ms": disarmed_at,
        "disarm_after_touchdown_s": _seconds(touchdown, disarm_text_at),
        "disarm_after_on_ground_s": _seconds(on_ground_at, disarm_text_at),
        "on_ground_after_touchdown_s": _seconds(touchdown, on_ground_at),
        "hit_ground_ms": next((t for t, _, text in p.texts if t is not None and t >= land_at
                               and text.startswith("SIM Hit ground")), None),
        "land_texts": p.texts_since(land_at),
        "land_text_times": [[t, text] for t, _, text in p.texts if t is not None and t >= land_at],
        "last_positions": [[t, round(a, 3), round(v, 3)] for t, a, v in descent[-45:]],
    }


def probe_old_launch(p: Probe) -> dict[str, Any]:
    """(e) Targets streamed right after NAV_TAKEOFF's ACK: on the pad, then auto-disarmed."""
    armed_at = _armed_in_guided(p)
    ground_alt = p.alt_m
    takeoff_ack = p.takeoff(TAKEOFF_ALT_M)
    p.stream_targets(0.0, 0.0, -TAKEOFF_ALT_M)
    states, max_alt = _until_disarmed(p)
    p.stream_targets(0.0, 0.0, 0.0)
    p._target = None
    p.run_for(0.5)
    text_at = p.text_time("Disarming motors", armed_at)
    return {
        "takeoff_ack": takeoff_ack,
        "landed_states": sorted(s for s in states if s is not None),
        "climb_m": _round(_sub(max_alt, ground_alt)),
        "disarm_text": text_at is not None,
        "disarm_after_arming_s": _seconds(armed_at, text_at),
        "texts": p.texts_since(armed_at),
    }


def probe_unknown_ids(p: Probe) -> dict[str, Any]:
    """(f) REQUEST_MESSAGE and SET_MESSAGE_INTERVAL of a message id that does not exist."""
    p.heartbeat()
    p.run_heartbeats(1)
    n = len(p.texts)
    request = p.command(M.MAV_CMD_REQUEST_MESSAGE, UNKNOWN_MESSAGE_ID)
    p.run_heartbeats(1)
    request_texts = p.texts_since(None, n)
    n = len(p.texts)
    interval = p.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, UNKNOWN_MESSAGE_ID, 100_000)
    p.run_heartbeats(1)
    return {
        "request_message": request,
        "request_message_texts": request_texts,
        "set_message_interval": interval,
        "set_message_interval_texts": p.texts_since(None, n),
    }


def probe_interval_zero(p: Probe) -> dict[str, Any]:
    """(g) ATTITUDE at 10 Hz, then SET_MESSAGE_INTERVAL 0: does it go on, and how fast?"""
    p.heartbeat()
    p.run_heartbeats(1)
    first = p.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10.0)
    for _ in range(3):  # SITL forgets an interval asked for while it finishes booting
        p.run_heartbeats(1)
        if any(k == "ATTITUDE" for _, k in p.received):
            break
        first = p.interval(M.MAVLINK_MSG_ID_ATTITUDE, 10.0)
    p.run_heartbeats(3)
    streaming = [t for t, k in p.received if k == "ATTITUDE" and t is not None]
    n = len(p.received)
    zero = p.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0)
    p.run_heartbeats(1)  # let what was already on its way arrive
    m = len(p.received)
    p.run_heartbeats(4)
    after = [t for t, k in p.received[m:] if k == "ATTITUDE"]
    beats = sum(1 for _, k in p.received[m:] if k == "HEARTBEAT")
    return {
        "ack_10hz": first,
        "attitude_hz_at_10hz": _rate(streaming),
        "ack_zero": zero,
        "attitudes_right_after_zero": sum(1 for _, k in p.received[n:m] if k == "ATTITUDE"),
        "attitudes_after_zero": len(after),
        "heartbeats_after_zero": beats,
        "attitude_per_heartbeat_after_zero": round(len(after) / beats, 2) if beats else None,
        "streams_after_zero": len(after) > 0,
    }


def probe_interval_before_heartbeat(p: Probe) -> dict[str, Any]:
    """ATTITUDE asked for at once on connecting, before the first heartbeat: does it come?"""
    p.heartbeat()
    result = p.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    beats_at_ack = p.heartbeats
    p.run_heartbeats(5)
    return {
        "ack": result,
        "heartbeats_before_ack": beats_at_ack,
        "attitudes": p.counts.get("ATTITUDE", 0),
        "streams": p.counts.get("ATTITUDE", 0) > 0,
    }


def probe_guided_at_boot(p: Probe) -> dict[str, Any]:
    """GUIDED set at the first heartbeat, while the autopilot boots: does it stay?"""
    p.heartbeat()
    p.run_heartbeats(1)
    result = p.set_mode(GUIDED)
    modes = []
    for _ in range(6):
        p.run_heartbeats(1)
        modes.append(p.mode)
    return {
        "ack": result,
        "modes": modes,
        "mode_after": p.mode,
        "texts": [[sev, text] for _, sev, text in p.texts if "ode" in text],
    }


def probe_unknown_mode(p: Probe) -> dict[str, Any]:
    """(h) MAV_CMD_DO_SET_MODE with custom mode 99: the result, the text, the mode after."""
    p.heartbeat()
    p.run_heartbeats(1)
    mode_before = p.mode
    n = len(p.texts)
    result = p.set_mode(UNKNOWN_MODE)
    p.run_heartbeats(2)
    return {
        "ack": result,
        "texts": p.texts_since(None, n),
        "mode_before": mode_before,
        "mode_after": p.mode,
    }


def probe_rtl_on_ground(p: Probe) -> dict[str, Any]:
    """(k) RTL while armed on the pad: accepted, stays on the ground, auto-disarmed."""
    armed_at = _armed_in_guided(p)
    ground_alt = p.alt_m
    n = len(p.texts)
    rtl = p.set_mode(RTL)
    states, max_alt = _until_disarmed(p)
    p.run_for(0.5)
    text_at = p.text_time("Disarming motors", armed_at)
    return {
        "rtl_ack": rtl,
        "mode_after": p.mode,
        "landed_states": sorted(s for s in states if s is not None),
        "climb_m": _round(_sub(max_alt, ground_alt)),
        "disarm_text": text_at is not None,
        "disarm_after_arming_s": _seconds(armed_at, text_at),
        "texts": p.texts_since(None, n),
    }


PROBES: dict[str, Callable[[Probe], dict[str, Any]]] = {
    "streams": probe_streams,
    "arm_early": probe_arm_early,
    "prearm": probe_prearm,
    "flight": probe_flight,
    "old_launch": probe_old_launch,
    "unknown_ids": probe_unknown_ids,
    "interval_zero": probe_interval_zero,
    "unknown_mode": probe_unknown_mode,
    "interval_before_heartbeat": probe_interval_before_heartbeat,
    "guided_at_boot": probe_guided_at_boot,
    "rtl_on_ground": probe_rtl_on_ground,
}


# -- helpers --------------------------------------------------------------------------------


def _rate(times_ms: list[int]) -> float | None:
    """Messages per second of the autopilot's time, from their (clock) times."""
    if len(times_ms) < 3 or times_ms[-1] <= times_ms[0]:
        return None
    return round((len(times_ms) - 1) / ((times_ms[-1] - times_ms[0]) / 1e3), 2)


def _touchdown(descent: list[tuple[int, float, float]]) -> int | None:
    """The first time the estimate is within 5 cm of where the landing ends (its median)."""
    if len(descent) < 10:
        return None
    rest = sorted(alt for _, alt, _ in descent[-10:])
    ground = rest[len(rest) // 2]
    return next((t for t, alt, _ in descent if alt <= ground + 0.05), None)


def _climb_s(states: list[list[Any]]) -> float | None:
    """From the first TAKEOFF to the first IN_AIR, seconds."""
    start = next((t for t, s, _ in states if s == TAKEOFF), None)
    end = next((t for t, s, _ in states if s == IN_AIR), None)
    return _seconds(start, end)


def _descent_rate(descent: list[tuple[int, float, float]]) -> float | None:
    """The median sink rate while more than 1 m above where the landing ends."""
    if not descent:
        return None
    ground = descent[-1][1]
    rates = sorted(-v for _, a, v in descent if a > ground + 1.0)
    return round(rates[len(rates) // 2], 2) if rates else None


def _seconds(start_ms: int | None, end_ms: int | None) -> float | None:
    if start_ms is None or end_ms is None:
        return None
    return round((end_ms - start_ms) / 1e3, 2)


def _sub(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def _round(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else round(value, 2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="probes.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("name", nargs="?", choices=sorted(PROBES))
    parser.add_argument("--connect", default="tcp:127.0.0.1:5760")
    parser.add_argument("--wall-timeout", type=float, default=90.0)
    parser.add_argument("--list", action="store_true", help="list the probes")
    args = parser.parse_args(argv)
    if args.list or args.name is None:
        for name, probe in PROBES.items():
            print(f"{name:14} {(probe.__doc__ or '').strip()}")
        return 0
    p: Probe | None = None
    try:
        p = Probe(args.connect, args.wall_timeout)
        outcome = PROBES[args.name](p)
    except ProbeError as exc:
        outcome = {"error": str(exc)}
    if p is not None:
        outcome["end_ms"] = p.t_ms
        outcome["counts"] = p.counts
    print(json.dumps({"ev": "outcome", "probe": args.name, **outcome}), flush=True)
    return 1 if "error" in outcome else 0


if __name__ == "__main__":
    sys.exit(main())
