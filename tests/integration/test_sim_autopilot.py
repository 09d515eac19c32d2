"""The simulated ArduCopter, driven over real sockets by a plain pymavlink client.

Most tests step the autopilot from the test thread (deterministic and fast): each step reads
what the client sent, and the client then drains what the step sent. Ports are picked by the
kernel (``tcpin:127.0.0.1:0``; ``SimAutopilot.port`` says which), so no two tests race for one.

The tests named in :data:`alligatr.sim.arducopter.BEHAVIOURS` hold the simulation to ArduCopter's
source (ArduPilot master at 90700977c5) and to what its SITL was seen to do; their assertions
use the exact texts, severities and acknowledgement results ArduCopter sends. Times are the
autopilot's simulated ones: a message is stamped with the autopilot's time after the step that
sent it, so an acknowledgement and the texts it caused carry the same stamp.
"""

from __future__ import annotations

import inspect
import itertools
import math
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from children import default_signals, stop
from pymavlink import mavutil

from alligatr.mission.model import Mission
from alligatr.sim import arducopter
from alligatr.sim.autopilot import ARDUCOPTER_DEFAULTS, FIELD_READY, MODES, SimAutopilot
from alligatr.validation import load
from alligatr.vehicles.preflight import PARAMETERS, check, describe, read_parameters

_MAV = mavutil.mavlink
DT = 0.02
POSITION_ONLY = 0b110111111000  # 3576: what a companion streams to hold a position
POSITION_AND_YAW = 0b100111111000
VELOCITY_ONLY = 0b110111000111
BANNER = b"ArduCopter V4.7.0-dev (booting)\r\n"

ACCEPTED = _MAV.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = _MAV.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = _MAV.MAV_RESULT_DENIED
UNSUPPORTED = _MAV.MAV_RESULT_UNSUPPORTED
FAILED = _MAV.MAV_RESULT_FAILED
CRITICAL, WARNING, NOTICE, INFO = (_MAV.MAV_SEVERITY_CRITICAL, _MAV.MAV_SEVERITY_WARNING,
                                   _MAV.MAV_SEVERITY_NOTICE, _MAV.MAV_SEVERITY_INFO)
ON_GROUND, IN_AIR, TAKEOFF, LANDING = (_MAV.MAV_LANDED_STATE_ON_GROUND,
                                       _MAV.MAV_LANDED_STATE_IN_AIR,
                                       _MAV.MAV_LANDED_STATE_TAKEOFF,
                                       _MAV.MAV_LANDED_STATE_LANDING)

MSG_HEARTBEAT = _MAV.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = _MAV.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = _MAV.MAVLINK_MSG_ID_ATTITUDE
MSG_LOCAL_POSITION_NED = _MAV.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GLOBAL_POSITION_INT = _MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_AUTOPILOT_VERSION = _MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_EKF_STATUS_REPORT = _MAV.MAVLINK_MSG_ID_EKF_STATUS_REPORT
MSG_HOME_POSITION = _MAV.MAVLINK_MSG_ID_HOME_POSITION
MSG_EXTENDED_SYS_STATE = _MAV.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_UNKNOWN = 65000
CMD_NAV_RETURN_TO_LAUNCH = _MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_NAV_LAND = _MAV.MAV_CMD_NAV_LAND
CMD_NAV_TAKEOFF = _MAV.MAV_CMD_NAV_TAKEOFF
CMD_DO_SET_MODE = _MAV.MAV_CMD_DO_SET_MODE
CMD_DO_CHANGE_SPEED = _MAV.MAV_CMD_DO_CHANGE_SPEED
CMD_COMPONENT_ARM_DISARM = _MAV.MAV_CMD_COMPONENT_ARM_DISARM
CMD_RUN_PREARM_CHECKS = _MAV.MAV_CMD_RUN_PREARM_CHECKS
CMD_SET_MESSAGE_INTERVAL = _MAV.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_REQUEST_MESSAGE = _MAV.MAV_CMD_REQUEST_MESSAGE
CMD_REQUEST_AUTOPILOT_CAPABILITIES = _MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
FLAG_CUSTOM_MODE = _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
FLAG_SAFETY_ARMED = _MAV.MAV_MODE_FLAG_SAFETY_ARMED
FLAG_GUIDED = _MAV.MAV_MODE_FLAG_GUIDED_ENABLED
FLAG_STABILIZE = _MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
FLAG_MANUAL_INPUT = _MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
STATE_STANDBY, STATE_ACTIVE, STATE_CRITICAL = (_MAV.MAV_STATE_STANDBY, _MAV.MAV_STATE_ACTIVE,
                                               _MAV.MAV_STATE_CRITICAL)
PREARM_BIT = _MAV.MAV_SYS_STATUS_PREARM_CHECK
EKF_POS_HORIZ_ABS = _MAV.EKF_POS_HORIZ_ABS
FORCE_ARM, FORCE_ARM_DISARM = 2989, 21196
SPOOL_TIME_S = 0.5  # MOT_SPOOL_TIME
ARMING_DELAY_S = 2.0  # ArduCopter's ARMING_DELAY_SEC
LIFT_S = 0.3  # the take-off's throttle ramp until the climb is detected (SITL: ~0.3 s)
GUIDED, LOITER, RTL, LAND = MODES["GUIDED"], MODES["LOITER"], MODES["RTL"], MODES["LAND"]
# Boot timings as ArduCopter's SITL has them: gyros consistent at ~20 s (accels at ~10 s), the
# EKF's origin at ~20 s and its use of GPS at ~41 s (its attitude from ~4 s).
SITL_LIKE: dict[str, Any] = {"ekf_ready_s": 41.0, "imu_settle_s": 20.0,
                             "params": {"FENCE_ENABLE": 0.0}}


@dataclass(frozen=True)
class Sample:
    """The truth after one step: what the tests compare the messages with."""

    t: float
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    landed_state: int
    armed: bool
    mode: str


@dataclass
class Link:
    """An autopilot and a pymavlink client on its socket, pumped from the test thread."""

    ap: SimAutopilot
    client: Any
    messages: list[tuple[float, Any]] = field(default_factory=list)  # (sim time, message)
    samples: list[Sample] = field(default_factory=list)
    gcs_heartbeats: bool = False  # send a GCS heartbeat every simulated second, as a GCS does
    gcs_system: int = 255  # the system id those heartbeats come from (MAV_GCS_SYSID's default)
    every_step: list[Callable[[], None]] = field(default_factory=list)
    _next_beat_s: float = 0.0

    def step(self) -> None:
        if self.gcs_heartbeats and self.ap.time_s >= self._next_beat_s:
            self.heartbeat(self.gcs_system, 190, kind=_MAV.MAV_TYPE_GCS)
            self._next_beat_s = self.ap.time_s + 1.0
        for hook in self.every_step:
            hook()
        self.ap.step(DT)
        d, c = self.ap.drone, self.ap.copter
        self.samples.append(Sample(self.ap.time_s, *d.position, *d.velocity, c.landed_state,
                                   c.armed, c.mode))

    def drain(self) -> list[Any]:
        got = []
        while (msg := self.client.recv_match(blocking=False)) is not None:
            if msg.get_type() != "BAD_DATA":
                got.append(msg)
                self.messages.append((self.ap.time_s, msg))
        return got

    def pump(self, seconds: float) -> list[Any]:
        got = []
        for _ in range(round(seconds / DT)):
            self.step()
            got.extend(self.drain())
        return got

    def pump_to(self, time_s: float) -> None:
        self.pump(max(0.0, time_s - self.ap.time_s))

    def pump_until(self, predicate: Callable[[Any], bool], max_s: float) -> Any:
        for _ in range(round(max_s / DT)):
            self.step()
            for msg in self.drain():
                if predicate(msg):
                    return msg
        raise AssertionError(f"nothing matched within {max_s} s of simulated time")

    def until(self, condition: Callable[[], bool], max_s: float) -> float:
        """Step until ``condition()`` holds; the time it first held."""
        for _ in range(round(max_s / DT)):
            self.step()
            self.drain()
            if condition():
                return self.ap.time_s
        raise AssertionError(f"the condition did not hold within {max_s} s of simulated time")

    @property
    def last_gcs_beat_s(self) -> float:
        return self._next_beat_s - 1.0

    def heartbeat(self, system: int, component: int, kind: int = _MAV.MAV_TYPE_GCS) -> None:
        mav = self.client.mav
        saved = mav.srcSystem, mav.srcComponent
        mav.srcSystem, mav.srcComponent = system, component
        try:
            mav.heartbeat_send(kind, _MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        finally:
            mav.srcSystem, mav.srcComponent = saved

    def command(self, command: int, *params: float) -> Any:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.client.mav.command_long_send(1, 1, command, 0, *p)
        return self.pump_until(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command,
                               max_s=1.0)

    def exchange(self, command: int, *params: float) -> tuple[Any, list[tuple[int, str]]]:
        """A command's acknowledgement and the texts sent with it, which must follow it."""
        start = len(self.messages)
        ack = self.command(command, *params)
        index = next(i for i in range(start, len(self.messages)) if self.messages[i][1] is ack)
        at = self.messages[index][0]
        before = [m.text for t, m in self.messages[start:index]
                  if t == at and m.get_type() == "STATUSTEXT"]
        assert before == [], f"told before the acknowledgement: {before}"
        return ack, [(m.severity, m.text) for t, m in self.messages[index + 1:]
                     if t == at and m.get_type() == "STATUSTEXT"]

    def ack_time(self, ack: Any) -> float:
        return next(t for t, m in self.messages if m is ack)

    def set_mode(self, number: int) -> Any:
        return self.command(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, number)

    def arm(self, *params: float) -> Any:
        return self.command(CMD_COMPONENT_ARM_DISARM, 1, *params)

    def takeoff(self, altitude_m: float, pilot_may_navigate: float = 0.0) -> Any:
        return self.command(CMD_NAV_TAKEOFF, 0, 0, pilot_may_navigate, 0, 0, 0, altitude_m)

    def target(self, north_m: float, east_m: float, down_m: float,
               mask: int = POSITION_ONLY, yaw_rad: float = 0.0,
               frame: int = _MAV.MAV_FRAME_LOCAL_NED) -> None:
        self.client.mav.set_position_target_local_ned_send(
            0, 1, 1, frame, mask, north_m, east_m, down_m, 0, 0, 0, 0, 0, 0, yaw_rad, 0)

    def param_set(self, name: str, value: float) -> None:
        self.client.mav.param_set_send(1, 1, name.encode("ascii"), value,
                                       _MAV.MAV_PARAM_TYPE_REAL32)
        echo = self.pump_until(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name,
                               1.0)
        assert echo.param_value == pytest.approx(value)

    def of_type(self, kind: str, since_s: float = 0.0) -> list[Any]:
        return [m for t, m in self.messages if m.get_type() == kind and t >= since_s]

    def timed(self, kind: str, since_s: float = 0.0) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.messages if m.get_type() == kind and t >= since_s]

    def last(self, kind: str) -> Any:
        found = self.of_type(kind)
        assert found, f"no {kind} received"
        return found[-1]

    def texts(self, since_s: float = 0.0) -> list[tuple[int, str]]:
        return [(m.severity, m.text) for m in self.of_type("STATUSTEXT", since_s)]

    def text_times(self, text: str) -> list[float]:
        return [t for t, m in self.timed("STATUSTEXT") if m.text == text]

    def stream(self, message_id: int, interval_us: float) -> None:
        assert self.command(CMD_SET_MESSAGE_INTERVAL, message_id, interval_us).result == ACCEPTED

    def ready_in_guided(self) -> None:
        """GUIDED (accepted disarmed) and past the pre-arm checks (the EKF uses GPS)."""
        assert self.set_mode(GUIDED).result == ACCEPTED
        if self.ap.copter.prearm_failures():
            self.until(lambda: not self.ap.copter.prearm_failures(), 60.0)

    def airborne_in_guided(self, altitude_m: float = 5.0) -> None:
        """GUIDED, armed once the pre-arm checks pass, and climbed to ``altitude_m``.

        The take-off waits out the arming delay and the motors' spool-up, then climbs; it is
        complete (IN_AIR) at the altitude.
        """
        self.ready_in_guided()
        assert self.arm().result == ACCEPTED
        assert self.takeoff(altitude_m).result == ACCEPTED
        self.until(lambda: self.ap.copter.landed_state == IN_AIR
                   and abs(self.ap.drone.position[2] - altitude_m) < 0.01, 30.0)

    def fly_to(self, north_m: float, east_m: float, down_m: float, max_s: float = 30.0) -> None:
        self.target(north_m, east_m, down_m)
        self.until(lambda: self.ap.drone.position == pytest.approx((east_m, north_m, -down_m),
                                                                   abs=1e-3)
                   and self.ap.drone.velocity == (0.0, 0.0, 0.0), max_s)

    def since(self, t: float) -> list[Sample]:
        return [s for s in self.samples if s.t >= t - 1e-9]


@pytest.fixture
def connect() -> Iterator[Callable[..., Link]]:
    opened: list[Link] = []

    def open_link(url: str = "tcpin:127.0.0.1:0", **options: Any) -> Link:
        ap = SimAutopilot(url, **options)
        client = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ap.port}", source_system=255)
        link = Link(ap, client)
        opened.append(link)
        return link

    yield open_link
    for link in opened:
        link.client.close()
        link.ap.close()


def _hz_heartbeat_times(t: float) -> bool:
    """The 1 Hz heartbeat goes out at 0.02 s and every second after it."""
    return abs((t - DT) - round(t - DT)) < 1e-6


# -- the documentation's table, and MAVLink's numbers ------------------------------------------


def test_every_behaviour_names_a_test_in_this_file():
    here = sys.modules[__name__]
    names = {name for name, value in vars(here).items()
             if name.startswith("test_") and inspect.isfunction(value)}
    assert arducopter.BEHAVIOURS
    for behaviour in arducopter.BEHAVIOURS:
        path, _, function = behaviour.test.partition("::")
        assert path == "integration/test_sim_autopilot.py", behaviour.test
        assert Path(__file__).resolve().relative_to(Path(__file__).resolve().parents[1]) == Path(
            path)
        assert function in names, f"{behaviour.test} does not exist"
        assert behaviour.what
        assert behaviour.source


def test_the_mavlink_numbers_are_pymavlink_s():
    for name in ("ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED"):
        assert getattr(arducopter, name) == getattr(_MAV, f"MAV_RESULT_{name}"), name
    for name in ("CRITICAL", "WARNING", "NOTICE", "INFO"):
        assert getattr(arducopter, name) == getattr(_MAV, f"MAV_SEVERITY_{name}"), name
    for name in ("ON_GROUND", "IN_AIR", "TAKEOFF", "LANDING"):
        assert getattr(arducopter, name) == getattr(_MAV, f"MAV_LANDED_STATE_{name}"), name
    assert arducopter.MODES is MODES
    for name, number in arducopter.MODES.items():
        assert mavutil.mode_mapping_acm[number] == name


# -- streams ----------------------------------------------------------------------------------


def test_heartbeat_is_sent_at_1_hz_with_the_mode_and_the_armed_flag(connect):
    link = connect()
    link.pump(10.0)
    beats = link.timed("HEARTBEAT")
    assert len(beats) == 10
    assert {round(b - a, 6) for (a, _), (b, _) in itertools.pairwise(beats)} == {1.0}
    first = beats[0][1]
    assert first.type == _MAV.MAV_TYPE_QUADROTOR
    assert first.autopilot == _MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert first.custom_mode == MODES["STABILIZE"]
    assert first.base_mode == FLAG_CUSTOM_MODE | FLAG_STABILIZE | FLAG_MANUAL_INPUT
    assert first.system_status == STATE_STANDBY
    assert (first.get_srcSystem(), first.get_srcComponent()) == (1, 1)

    link.pump(0.3)  # between two of the 1 Hz ones
    ack = link.set_mode(GUIDED)  # a mode change sends one at once
    assert ack.result == ACCEPTED
    [beat] = [m for t, m in link.timed("HEARTBEAT") if t == link.ack_time(ack)]
    assert beat.custom_mode == GUIDED
    assert beat.base_mode & FLAG_GUIDED
    assert not beat.base_mode & FLAG_SAFETY_ARMED
    assert link.arm().result == ACCEPTED
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.base_mode & FLAG_SAFETY_ARMED
    assert beat.system_status == STATE_STANDBY  # armed, but landed
    assert link.takeoff(5.0).result == ACCEPTED
    link.until(lambda: link.ap.copter.landed_state != ON_GROUND, 5.0)
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.system_status == STATE_ACTIVE

    failing = connect()  # a failsafe makes it CRITICAL
    failing.gcs_heartbeats = True
    failing.pump(3.0)
    failing.gcs_heartbeats = False
    failing.until(lambda: failing.ap.copter.gcs_failsafe, 6.0)
    beat = failing.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.system_status == STATE_CRITICAL
    assert failing.texts()[-1:] == [(WARNING, "GCS Failsafe")]  # disarmed: nothing to do
    failing.gcs_heartbeats = True
    failing.until(lambda: not failing.ap.copter.gcs_failsafe, 2.0)
    assert failing.texts()[-1] == (WARNING, "GCS Failsafe Cleared")
    beat = failing.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.system_status == STATE_STANDBY


def test_until_its_start_up_ends_it_says_boot_refuses_to_arm_and_then_forgets_streams(connect):
    link = connect(start_up_s=2.0)
    link.pump(0.1)
    assert link.last("HEARTBEAT").system_status == _MAV.MAV_STATE_BOOT
    link.stream(MSG_ATTITUDE, 100_000)  # acknowledged, and streamed for now
    assert link.set_mode(GUIDED).result == ACCEPTED
    ack, texts = link.exchange(_MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: System not initialised")])
    link.pump(1.0)
    assert link.of_type("ATTITUDE")
    link.pump_to(2.5)
    [ready] = link.text_times("ArduPilot Ready")
    assert ready == pytest.approx(2.0, abs=DT)
    # Its start-up over: STABILIZE again (INITIAL_MODE), the status STANDBY, and ATTITUDE's
    # interval, asked for while it booted, forgotten; asked for again, it streams.
    beat = link.last("HEARTBEAT")
    assert (beat.custom_mode, beat.system_status) == (MODES["STABILIZE"], STATE_STANDBY)
    link.pump(2.0)
    assert not link.of_type("ATTITUDE", since_s=ready + 0.1)
    link.stream(MSG_ATTITUDE, 100_000)
    link.pump(1.0)
    assert len(link.of_type("ATTITUDE", since_s=link.ap.time_s - 1.0)) >= 9


def test_nothing_but_heartbeat_and_statustext_is_streamed_until_asked_for(connect):
    link = connect()
    link.pump(7.0)
    assert {m.get_type() for _, m in link.messages} == {"HEARTBEAT", "STATUSTEXT"}
    assert len(link.of_type("HEARTBEAT")) == 7
    ack = link.command(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, 100_000)
    assert ack.result == ACCEPTED
    start = link.ap.time_s
    link.pump(2.0)
    attitudes = link.of_type("ATTITUDE", since_s=start)
    assert 19 <= len(attitudes) <= 21
    gaps = {b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(attitudes)}
    assert gaps == {100}
    link.stream(MSG_ATTITUDE, 100_999)  # whole milliseconds, as ArduCopter keeps them
    start = link.ap.time_s
    link.pump(1.0)
    attitudes = link.of_type("ATTITUDE", since_s=start)
    assert {b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(attitudes)} == {100}
    link.stream(MSG_ATTITUDE, -1)  # stop
    stopped = link.ap.time_s
    link.pump(1.0)
    assert link.of_type("ATTITUDE", since_s=stopped + DT) == []
    link.stream(MSG_ATTITUDE, 500_000)
    link.stream(MSG_ATTITUDE, 0)  # the default rate: Copter's stream rates are all 0 Hz
    stopped = link.ap.time_s
    link.pump(2.0)
    assert link.of_type("ATTITUDE", since_s=stopped + DT) == []

    link.stream(MSG_HEARTBEAT, 250_000)  # HEARTBEAT's own rate can be set
    fast = link.ap.time_s
    link.pump(2.0)
    assert 7 <= len(link.of_type("HEARTBEAT", since_s=fast + DT)) <= 9
    link.stream(MSG_HEARTBEAT, 0)  # its default: 1 Hz
    again = link.ap.time_s
    link.pump(3.0)
    assert 3 <= len(link.of_type("HEARTBEAT", since_s=again + DT)) <= 4
    link.stream(MSG_HEARTBEAT, -1)
    silent = link.ap.time_s
    link.pump(3.0)
    assert link.of_type("HEARTBEAT", since_s=silent + DT) == []
    link.stream(MSG_HEARTBEAT, 1_000_000)

    ack, texts = link.exchange(CMD_SET_MESSAGE_INTERVAL, MSG_UNKNOWN, 100_000)
    assert ack.result == DENIED
    assert texts == [(INFO, f"No ap_message for mavlink id ({MSG_UNKNOWN})")]
    ack, texts = link.exchange(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, 100_000, 1)
    assert (ack.result, texts) == (DENIED, [])  # a response target
    assert link.command(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, 2_999).result == DENIED  # fast
    assert link.command(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, -2).result == DENIED
    assert link.command(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, 3_000).result == ACCEPTED
    link.stream(MSG_ATTITUDE, -1)
    quiet = link.ap.time_s
    link.pump(1.0)
    assert {m.get_type() for _, m in link.messages if _ > quiet + DT} <= {"HEARTBEAT"}


def test_request_message_sends_one_and_unknown_streams_are_refused(connect):
    link = connect(ekf_ready_s=5.0)
    link.pump(0.5)
    start = len(link.messages)
    ack = link.command(CMD_REQUEST_MESSAGE, MSG_ATTITUDE)
    assert ack.result == ACCEPTED
    link.pump(2.0)
    kinds = [m.get_type() for _, m in link.messages[start:]]
    assert kinds.count("ATTITUDE") == 1
    assert kinds.index("COMMAND_ACK") < kinds.index("ATTITUDE")  # after its acknowledgement

    assert link.command(CMD_REQUEST_MESSAGE, MSG_UNKNOWN).result == FAILED
    assert link.command(CMD_SET_MESSAGE_INTERVAL, MSG_UNKNOWN, 100_000).result == DENIED
    # Known, but there is no position yet: accepted, and nothing is sent.
    assert link.command(CMD_REQUEST_MESSAGE, MSG_LOCAL_POSITION_NED).result == ACCEPTED
    link.pump(1.0)
    assert link.of_type("LOCAL_POSITION_NED") == []
    link.pump_to(5.1)
    assert link.command(CMD_REQUEST_MESSAGE, MSG_LOCAL_POSITION_NED).result == ACCEPTED
    link.pump(1.0)
    assert len(link.of_type("LOCAL_POSITION_NED")) == 1

    assert link.command(CMD_REQUEST_MESSAGE, MSG_EXTENDED_SYS_STATE).result == ACCEPTED
    link.pump(0.5)
    [state] = link.of_type("EXTENDED_SYS_STATE")
    assert (state.vtol_state, state.landed_state) == (_MAV.MAV_VTOL_STATE_MC, ON_GROUND)
    assert link.command(CMD_REQUEST_MESSAGE, MSG_AUTOPILOT_VERSION).result == ACCEPTED
    assert link.command(CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == ACCEPTED
    link.pump(0.5)
    versions = link.of_type("AUTOPILOT_VERSION")
    assert len(versions) == 2
    assert versions[0].flight_sw_version == (4 << 24) | (7 << 16) | (
        0 << 8) | _MAV.FIRMWARE_VERSION_TYPE_DEV
    assert versions[0].capabilities & _MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    link.pump(3.0)
    assert link.of_type("EXTENDED_SYS_STATE") == [state]  # once, not a stream


def test_local_position_ned_appears_only_once_the_ekf_uses_gps(connect):
    link = connect(ekf_ready_s=5.0)
    link.pump(0.1)
    link.stream(MSG_LOCAL_POSITION_NED, 100_000)
    link.stream(MSG_EKF_STATUS_REPORT, 500_000)
    link.stream(MSG_HOME_POSITION, 1_000_000)
    link.stream(MSG_GLOBAL_POSITION_INT, 500_000)
    link.pump(8.0)
    positions = link.timed("LOCAL_POSITION_NED")
    assert positions
    assert 5000 <= positions[0][1].time_boot_ms <= 5100
    assert len(positions) >= 28
    assert link.text_times("EKF3 IMU0 origin set") == [pytest.approx(2.5)]
    assert link.text_times("EKF3 IMU0 is using GPS") == [pytest.approx(5.0)]
    assert {s for s, text in link.texts() if text.startswith("EKF3")} == {INFO}
    homes = link.timed("HOME_POSITION")
    assert homes
    assert homes[0][0] >= 2.5  # home is the origin, set at half of ekf_ready_s
    assert (homes[0][1].latitude, homes[0][1].longitude) == (400_000_000, -1_050_000_000)
    fixes = link.timed("GLOBAL_POSITION_INT")
    assert all(m.lat == 0 for t, m in fixes if t < 2.5)  # no location before the origin
    assert all(m.lat == pytest.approx(400_000_000, abs=10) for t, m in fixes if t > 2.5)
    reports = link.timed("EKF_STATUS_REPORT")
    before = [m for t, m in reports if t < 5.0]
    assert before
    assert all(not m.flags & EKF_POS_HORIZ_ABS for m in before)
    assert all(m.flags & EKF_POS_HORIZ_ABS for t, m in reports if t > 5.0)


# -- pre-arm checks and arming -----------------------------------------------------------------


def _prearm_health(link: Link) -> list[tuple[float, bool]]:
    present = [m.onboard_control_sensors_present & PREARM_BIT for m in link.of_type("SYS_STATUS")]
    assert all(present)
    return [(t, bool(m.onboard_control_sensors_health & PREARM_BIT))
            for t, m in link.timed("SYS_STATUS")]


def test_the_prearm_bit_clears_once_the_sensors_settle_and_prearm_texts_wait_30_s(connect):
    link = connect(ekf_ready_s=10.0, imu_settle_s=4.0, params={"FENCE_ENABLE": 0.0})
    link.stream(MSG_SYS_STATUS, 100_000)
    link.pump_to(6.0)
    # STABILIZE needs no position: the checks pass once the gyros are consistent (4 s), at the
    # next of the 1 Hz runs.
    health = _prearm_health(link)
    assert all(m.onboard_control_sensors_enabled & PREARM_BIT for m in link.of_type("SYS_STATUS"))
    assert not any(ok for t, ok in health if t < 4.0)
    set_at = next(t for t, ok in health if ok)
    assert 4.0 < set_at <= 5.1
    assert all(ok for t, ok in health if t >= set_at)
    assert link.set_mode(GUIDED).result == ACCEPTED  # GUIDED needs a position: clear again
    link.pump_to(12.0)
    health = _prearm_health(link)
    assert not any(ok for t, ok in health if 7.1 <= t < 10.0)
    assert all(ok for t, ok in health if t >= 11.1)
    assert link.arm().result == ACCEPTED
    link.pump(1.0)
    assert all(ok for t, ok in _prearm_health(link) if t >= 11.1)  # set while armed
    assert link.command(CMD_COMPONENT_ARM_DISARM, 0).result == ACCEPTED

    # Failures are told only every 30 s, the first display 30 s after boot; but a pass that
    # turns into a failure is told at the next run, if 4 s have passed since the last display:
    # here GUIDED's need of a position, and then the ground station's heartbeats stopping.
    link.gcs_heartbeats = True
    link.pump_to(44.0)
    link.gcs_heartbeats = False
    link.until(lambda: link.ap.copter.gcs_failsafe, 6.0)
    [failsafe_at] = link.text_times("GCS Failsafe")
    link.pump_to(85.0)
    told = [(t, m.severity, m.text) for t, m in link.timed("STATUSTEXT")
            if m.text.startswith("PreArm")]
    assert [(s, text) for _, s, text in told] == [(CRITICAL, "PreArm: Need Position Estimate"),
                                                  (CRITICAL, "PreArm: GCS failsafe on"),
                                                  (CRITICAL, "PreArm: GCS failsafe on")]
    assert 7.0 < told[0][0] <= 9.05  # the run after the first failing one
    assert failsafe_at < told[1][0] <= failsafe_at + 2.05  # likewise
    assert told[2][0] - told[1][0] == pytest.approx(31.0, abs=0.05)  # then every 30 s
    assert not any(ok for t, ok in _prearm_health(link) if t > failsafe_at + 1.05)


def test_arming_too_early_is_failed_with_its_reasons_after_the_ack(connect):
    link = connect(**SITL_LIKE)  # SITL's defaults: no fence
    link.pump_to(3.0)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == FAILED
    assert texts == [(CRITICAL, "Arm: Accels inconsistent"), (CRITICAL, "Arm: EKF attitude is bad"),
                     (CRITICAL, "Arm: AHRS: not using configured AHRS type")]
    assert link.set_mode(GUIDED).result == ACCEPTED
    link.pump_to(6.5)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == FAILED
    assert texts == [(CRITICAL, "Arm: Accels inconsistent"),
                     (CRITICAL, "Arm: AHRS: waiting for home")]
    link.pump_to(15.0)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == FAILED
    assert texts == [(CRITICAL, "Arm: Gyros inconsistent"),
                     (CRITICAL, "Arm: AHRS: waiting for home")]
    link.pump_to(26.0)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: Need Position Estimate")])
    # The first spontaneous "PreArm:" comes 30 s after boot (SITL: 30.35 s).
    link.pump_to(40.0)
    prearm = [(t, m.severity, m.text) for t, m in link.timed("STATUSTEXT")
              if m.text.startswith("PreArm")]
    assert [(s, text) for _, s, text in prearm] == [(CRITICAL, "PreArm: Need Position Estimate")]
    assert 30.0 < prearm[0][0] <= 31.05
    assert not link.ap.armed
    link.pump_to(41.1)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Arming motors")])
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.base_mode & FLAG_SAFETY_ARMED

    fenced = connect(ekf_ready_s=41.0, imu_settle_s=20.0)  # the field-ready set: a circle fence
    fenced.pump_to(3.0)
    ack, texts = fenced.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [
        (CRITICAL, "Arm: Accels inconsistent"), (CRITICAL, "Arm: EKF attitude is bad"),
        (CRITICAL, "Arm: AHRS: waiting for home")])  # the fence needs a position, so home
    fenced.pump_to(26.0)
    ack, texts = fenced.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [
        (CRITICAL, "Arm: Fence enabled, need position estimate")])


def test_run_prearm_checks_tells_every_failure_now(connect):
    link = connect(**SITL_LIKE)
    link.stream(MSG_SYS_STATUS, 500_000)
    assert link.set_mode(GUIDED).result == ACCEPTED
    link.pump_to(8.0)
    ack, texts = link.exchange(CMD_RUN_PREARM_CHECKS)
    assert ack.result == ACCEPTED
    assert texts == [(CRITICAL, "PreArm: Accels inconsistent"),
                     (CRITICAL, "PreArm: AHRS: waiting for home")]
    link.pump_to(27.0)
    ack, texts = link.exchange(CMD_RUN_PREARM_CHECKS)
    assert (ack.result, texts) == (ACCEPTED, [(CRITICAL, "PreArm: Need Position Estimate")])
    assert not any(ok for _, ok in _prearm_health(link))
    link.pump_to(42.0)
    ack, texts = link.exchange(CMD_RUN_PREARM_CHECKS)
    assert (ack.result, texts) == (ACCEPTED, [])
    assert _prearm_health(link)[-1][1]
    assert link.arm().result == ACCEPTED
    ack, texts = link.exchange(CMD_RUN_PREARM_CHECKS)
    assert (ack.result, texts) == (TEMPORARILY_REJECTED, [])


def test_arming_checks_0_and_a_forced_arming_run_only_the_mandatory_checks(connect):
    link = connect(ekf_ready_s=10.0, imu_settle_s=20.0, params={"ARMING_CHECK": 0.0})
    link.stream(MSG_SYS_STATUS, 500_000)
    link.pump_to(3.0)  # the gyros are inconsistent, but they are not checked
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [
        (CRITICAL, "Arm: Fence enabled, need position estimate")])  # mandatory
    link.pump_to(10.5)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (ACCEPTED, [(WARNING, "Warning: Arming Checks Disabled"),
                                              (INFO, "Arming motors")])
    sys_status = link.last("SYS_STATUS")
    assert sys_status.onboard_control_sensors_present & PREARM_BIT
    assert not sys_status.onboard_control_sensors_enabled & PREARM_BIT
    assert not sys_status.onboard_control_sensors_health & PREARM_BIT

    forced = connect(ekf_ready_s=10.0, imu_settle_s=20.0)
    forced.pump_to(3.0)
    ack, texts = forced.exchange(CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM)
    # A forced arming whose mandatory checks fail runs (and tells) all of them too.
    assert (ack.result, texts) == (FAILED, [
        (CRITICAL, "Arm: Fence enabled, need position estimate"),
        (CRITICAL, "Arm: Accels inconsistent"),
        (CRITICAL, "Arm: AHRS: waiting for home")])
    forced.pump_to(10.5)
    ack, texts = forced.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: Gyros inconsistent")])
    assert forced.set_mode(LAND).result == ACCEPTED
    ack, texts = forced.exchange(CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM_DISARM)
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Arming motors")])  # even in LAND
    assert forced.ap.armed


def test_arming_in_a_mode_that_cannot_arm_is_refused_and_home_moves_to_the_copter(connect):
    link = connect()
    link.ready_in_guided()
    for mode in ("RTL", "LAND", "BRAKE", "AUTO"):
        assert link.set_mode(MODES[mode]).result == ACCEPTED  # disarmed: any mode
        ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
        assert (ack.result, texts) == (FAILED, [(CRITICAL, f"Arm: {mode} mode not armable")])
    assert not link.ap.armed
    assert link.set_mode(GUIDED).result == ACCEPTED
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Arming motors")])
    ack, again = link.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, again) == (ACCEPTED, [])  # already armed

    def home() -> Any:
        ack = link.command(CMD_REQUEST_MESSAGE, MSG_HOME_POSITION)
        assert ack.result == ACCEPTED
        link.pump(0.1)
        [sent] = [m for t, m in link.timed("HOME_POSITION") if t == link.ack_time(ack)]
        return sent

    assert (home().x, home().y) == (0.0, 0.0)
    assert link.takeoff(5.0).result == ACCEPTED
    link.until(lambda: link.ap.copter.landed_state == IN_AIR, 15.0)
    link.fly_to(10.0, 0.0, -5.0)
    assert link.set_mode(LAND).result == ACCEPTED
    link.until(lambda: not link.ap.armed, 30.0)
    assert (home().x, home().y) == (0.0, 0.0)  # landing does not move it
    assert link.set_mode(GUIDED).result == ACCEPTED
    assert link.arm().result == ACCEPTED
    moved = home()
    assert (moved.x, moved.y) == pytest.approx((10.0, 0.0), abs=1e-3)  # north, east
    assert moved.latitude == pytest.approx(400_000_000 + 10.0 / 6378137.0 * 180 / math.pi * 1e7,
                                           abs=2)
    assert moved.longitude == -1_050_000_000


# -- modes --------------------------------------------------------------------------------------


def test_guided_is_accepted_while_disarmed_and_an_unknown_mode_is_not(connect):
    link = connect(ekf_ready_s=20.0, imu_settle_s=1.0,
                   params={"FENCE_ENABLE": 0.0, "DISARM_DELAY": 0.0})
    link.pump(0.45)
    for mode in ("GUIDED", "LOITER", "RTL", "LAND", "BRAKE", "POSHOLD", "ALT_HOLD", "AUTO",
                 "STABILIZE"):
        ack, texts = link.exchange(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, MODES[mode])
        assert (ack.result, texts) == (ACCEPTED, []), mode  # no text on a success
        beats = [m for t, m in link.timed("HEARTBEAT") if t == link.ack_time(ack)]
        assert [b.custom_mode for b in beats] == [MODES[mode]], mode  # but a heartbeat
        assert not beats[0].base_mode & FLAG_SAFETY_ARMED
        assert link.ap.mode == mode
    ack = link.set_mode(MODES["STABILIZE"])  # already in it: nothing happens
    assert ack.result == ACCEPTED
    at = link.ack_time(ack)
    assert _hz_heartbeat_times(at) or not [t for t, _ in link.timed("HEARTBEAT") if t == at]

    ack, texts = link.exchange(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, 42)
    assert (ack.result, texts) == (FAILED, [(WARNING, "No such mode 42")])
    assert link.command(CMD_DO_SET_MODE, 0, GUIDED).result == DENIED  # no CUSTOM_MODE flag
    assert link.ap.mode == "STABILIZE"

    start = len(link.messages)
    link.client.mav.set_mode_send(1, FLAG_CUSTOM_MODE, LOITER)  # the SET_MODE message
    link.pump(1.0)
    assert link.ap.mode == "LOITER"
    assert [m for _, m in link.messages[start:] if m.get_type() == "COMMAND_ACK"] == []
    assert link.messages[start][1].get_type() == "HEARTBEAT"
    assert link.messages[start][1].custom_mode == LOITER
    link.client.mav.set_mode_send(1, FLAG_CUSTOM_MODE, 42)
    link.pump(0.2)
    assert link.texts()[-1] == (WARNING, "No such mode 42")
    assert [m for _, m in link.messages[start:] if m.get_type() == "COMMAND_ACK"] == []

    # Armed without a position (STABILIZE needs none, and there is no fence here).
    assert link.set_mode(MODES["STABILIZE"]).result == ACCEPTED
    link.pump_to(2.5)
    assert link.arm().result == ACCEPTED
    for mode in ("GUIDED", "LOITER", "RTL", "POSHOLD", "AUTO"):
        ack, texts = link.exchange(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, MODES[mode])
        assert (ack.result, texts) == (FAILED, [
            (WARNING, f"Mode change to {mode} failed: requires position")])
        assert link.ap.mode == "STABILIZE"
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert beat.custom_mode == MODES["STABILIZE"]
    assert link.set_mode(MODES["ALT_HOLD"]).result == ACCEPTED  # no position needed
    link.pump_to(20.1)
    assert link.set_mode(GUIDED).result == ACCEPTED
    ack, texts = link.exchange(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, MODES["AUTO"])
    assert (ack.result, texts) == (FAILED, [(WARNING, "Mode change to AUTO failed: init failed")])
    assert link.ap.mode == "GUIDED"
    assert link.ap.armed


# -- take-off -----------------------------------------------------------------------------------


def test_takeoff_is_refused_when_disarmed_and_when_not_in_guided(connect):
    link = connect(params={"DISARM_DELAY": 0.0})
    link.ready_in_guided()

    def no_text(ack: Any) -> None:
        assert [m for t, m in link.timed("STATUSTEXT") if t == link.ack_time(ack)] == []

    ack = link.takeoff(5.0)
    assert ack.result == FAILED  # disarmed
    no_text(ack)
    assert link.set_mode(MODES["STABILIZE"]).result == ACCEPTED
    assert link.arm().result == ACCEPTED
    ack = link.takeoff(5.0)
    assert ack.result == FAILED  # STABILIZE has no take-off
    no_text(ack)
    assert link.set_mode(MODES["ALT_HOLD"]).result == ACCEPTED
    ack = link.takeoff(5.0)
    assert ack.result == FAILED  # ALT_HOLD only when the pilot may navigate (param3)
    no_text(ack)
    assert link.takeoff(5.0, pilot_may_navigate=1.0).result == ACCEPTED
    for mode in ("LOITER", "POSHOLD"):
        assert link.set_mode(MODES[mode]).result == ACCEPTED
        assert link.takeoff(5.0).result == ACCEPTED
    link.pump(4.0)  # the pilot's throttle stick is down: accepted, but no climb
    assert link.ap.drone.position[2] == 0.0
    assert link.ap.copter.landed_state == ON_GROUND

    assert link.set_mode(GUIDED).result == ACCEPTED
    for altitude in (0.0, -3.0, math.inf):
        ack = link.takeoff(altitude)
        assert ack.result == FAILED, altitude  # not above where it is
        no_text(ack)
    for frame, result in ((_MAV.MAV_FRAME_LOCAL_NED, DENIED),
                          (_MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, ACCEPTED)):
        link.client.mav.command_int_send(1, 1, frame, CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0,
                                         5.0)
        ack = link.pump_until(lambda m: m.get_type() == "COMMAND_ACK", 1.0)
        assert (ack.command, ack.result) == (CMD_NAV_TAKEOFF, result)
        no_text(ack)
    link.until(lambda: link.ap.drone.position[2] > 1.0, 10.0)
    ack = link.takeoff(10.0)
    assert ack.result == FAILED  # already flying
    no_text(ack)
    link.until(lambda: link.ap.copter.landed_state == IN_AIR, 10.0)
    assert link.ap.drone.position[2] == pytest.approx(5.0, abs=0.03)  # param7 above home


def test_takeoff_in_guided_climbs_reporting_on_ground_takeoff_then_in_air(connect):
    link = connect()
    link.stream(MSG_LOCAL_POSITION_NED, 100_000)
    link.ready_in_guided()
    assert link.of_type("EXTENDED_SYS_STATE") == []  # only when asked for
    link.stream(MSG_EXTENDED_SYS_STATE, 100_000)
    arm = link.arm()
    assert arm.result == ACCEPTED
    armed_at = link.ack_time(arm)
    assert link.takeoff(9.144).result == ACCEPTED  # 30 ft
    link.pump(15.0)

    reported = [m.landed_state for m in link.of_type("EXTENDED_SYS_STATE")]
    assert [state for state, _ in itertools.groupby(reported)] == [ON_GROUND, TAKEOFF, IN_AIR]
    samples = link.since(armed_at)
    lift = next(s for s in samples if s.landed_state != ON_GROUND)
    assert lift.landed_state == TAKEOFF
    # The arming delay, the spool-up, the throttle ramp: SITL reported ON_GROUND for ~2.8 s.
    assert lift.t - armed_at == pytest.approx(ARMING_DELAY_S + SPOOL_TIME_S + LIFT_S, abs=0.05)
    assert all(s.z == 0.0 for s in samples if s.t < lift.t)
    done = next(s for s in samples if s.landed_state == IN_AIR)
    assert done.z == pytest.approx(9.144, abs=0.03)
    assert 4.5 < done.t - lift.t < 8.0  # SITL: 9.1 m in about 7 s
    climbing = [s for s in samples if lift.t <= s.t < done.t]
    assert all(s.landed_state == TAKEOFF for s in climbing)
    assert all(b.z >= a.z for a, b in itertools.pairwise(climbing))
    assert max(s.vz for s in climbing) <= 2.5  # WPNAV_SPEED_UP
    assert all(s.landed_state == IN_AIR for s in samples if s.t >= done.t)
    assert link.ap.drone.position[2] == pytest.approx(9.144, abs=1e-3)  # and it stays there
    assert link.last("LOCAL_POSITION_NED").z == pytest.approx(-9.144, abs=0.1)
    beats = link.timed("HEARTBEAT", since_s=armed_at)
    assert all(m.system_status == STATE_STANDBY for t, m in beats if t < lift.t)
    assert all(m.system_status == STATE_ACTIVE for t, m in beats if t > lift.t)

    slow = connect(params={"WPNAV_SPEED_UP": 100.0})  # 1 m/s
    slow.airborne_in_guided(9.144)
    vz = [s.vz for s in slow.samples]
    assert max(vz) == pytest.approx(1.0, abs=1e-6)


def test_the_old_launch_sequence_stays_on_the_pad_and_disarms_as_sitl_does(connect):
    link = connect()
    link.ready_in_guided()
    link.stream(MSG_EXTENDED_SYS_STATE, 100_000)
    arm = link.arm()
    assert arm.result == ACCEPTED
    armed_at = link.ack_time(arm)
    assert link.takeoff(9.144).result == ACCEPTED
    steps = itertools.count()
    link.every_step.append(  # the position to hold, streamed at 10 Hz from the take-off's ACK
        lambda: next(steps) % 5 == 0 and link.target(0.0, 0.0, -9.144, mask=POSITION_ONLY))
    link.until(lambda: not link.ap.armed, 15.0)
    link.pump(2.0)
    assert all(s.z == 0.0 for s in link.samples)  # it never left the ground
    assert {m.landed_state for m in link.of_type("EXTENDED_SYS_STATE")} == {ON_GROUND}
    [disarmed_at] = link.text_times("Disarming motors")
    assert disarmed_at - armed_at == pytest.approx(10.0, abs=2 * DT)  # DISARM_DELAY
    assert (INFO, "Disarming motors") in link.texts()
    assert not link.last("HEARTBEAT").base_mode & FLAG_SAFETY_ARMED

    airborne = connect()  # the same targets once it has lifted off are flown to
    airborne.ready_in_guided()
    assert airborne.arm().result == ACCEPTED
    assert airborne.takeoff(9.144).result == ACCEPTED
    airborne.until(lambda: airborne.ap.copter.landed_state == TAKEOFF, 5.0)
    airborne.every_step.append(lambda: airborne.target(0.0, 0.0, -9.144))
    airborne.pump(15.0)
    assert airborne.ap.armed
    assert airborne.ap.drone.position[2] == pytest.approx(9.144, abs=1e-3)
    assert airborne.ap.copter.landed_state == IN_AIR  # a position target ends the take-off


# -- GUIDED targets -----------------------------------------------------------------------------


def test_a_target_10_m_north_is_flown_to_in_the_ned_frame(connect):
    link = connect(params={"WPNAV_SPEED": 300.0})
    link.airborne_in_guided(5.0)
    link.stream(MSG_LOCAL_POSITION_NED, 100_000)
    link.stream(MSG_ATTITUDE, 100_000)
    start = link.ap.time_s
    link.target(10.0, 0.0, -5.0)
    link.pump(8.0)
    reported = link.last("LOCAL_POSITION_NED")
    assert (reported.x, reported.y, reported.z) == pytest.approx((10.0, 0.0, -5.0), abs=0.1)
    assert link.ap.drone.position == pytest.approx((0.0, 10.0, 5.0), abs=1e-3)
    speeds = [math.hypot(s.vx, s.vy) for s in link.since(start)]
    assert 2.9 < max(speeds) <= 3.0 + 1e-9  # WPNAV_SPEED
    link.target(10.0, 0.0, -5.0, POSITION_AND_YAW, yaw_rad=0.75 * math.pi)  # face south-east
    link.pump(3.0)
    assert link.last("ATTITUDE").yaw == pytest.approx(0.75 * math.pi, abs=0.01)
    assert link.ap.drone.yaw_rad == pytest.approx(-0.25 * math.pi, abs=1e-6)  # in ENU

    link.target(0.0, 5.0, 0.0, frame=_MAV.MAV_FRAME_LOCAL_OFFSET_NED)  # 5 m east of it
    link.pump(5.0)
    assert link.ap.drone.position == pytest.approx((5.0, 10.0, 5.0), abs=1e-3)
    link.target(2.0, 0.0, 0.0, frame=_MAV.MAV_FRAME_BODY_OFFSET_NED)  # 2 m ahead: south-east
    link.pump(5.0)
    step = 2.0 / math.sqrt(2.0)
    assert link.ap.drone.position == pytest.approx((5.0 + step, 10.0 - step, 5.0), abs=1e-3)
    link.target(0.0, 0.0, 0.0, POSITION_AND_YAW, yaw_rad=0.25 * math.pi,
                frame=_MAV.MAV_FRAME_BODY_NED)  # its yaw is relative: south
    link.pump(3.0)
    assert abs(link.last("ATTITUDE").yaw) == pytest.approx(math.pi, abs=0.01)

    here = link.ap.drone.position
    link.target(0.0, 0.0, -5.0, mask=VELOCITY_ONLY)  # velocity targets are not simulated
    link.pump(2.0)
    assert link.ap.drone.position == pytest.approx(here, abs=1e-6)
    # One ignored axis ignores the whole vector: vx is "used" here, so velocity is not.
    link.target(here[1], here[0] + 2.0, -5.0, mask=POSITION_ONLY & ~0b1000)
    link.pump(3.0)
    assert link.ap.drone.position == pytest.approx((here[0] + 2.0, here[1], 5.0), abs=1e-3)
    link.target(-20.0, 0.0, -5.0)
    link.pump(1.5)
    moving = link.ap.drone.velocity
    assert math.hypot(moving[0], moving[1]) > 2.0
    link.target(0.0, 0.0, 0.0, frame=_MAV.MAV_FRAME_GLOBAL)  # a frame it cannot take: stop
    link.pump(3.0)
    stopped = link.ap.drone.position
    assert link.ap.drone.velocity == (0.0, 0.0, 0.0)
    assert stopped[1] > 0.0  # far from the -20 m north it was flying to
    link.pump(2.0)
    assert link.ap.drone.position == stopped

    assert link.ap.operator_mode("LOITER")  # outside GUIDED targets are ignored
    link.target(10.0, 0.0, -5.0)
    link.pump(3.0)
    assert link.ap.drone.position == stopped
    assert link.last("HEARTBEAT").custom_mode == LOITER

    assert link.set_mode(GUIDED).result == ACCEPTED
    texts = len(link.texts())
    link.target(20.0, 0.0, -5.0)
    link.target(150.0, 0.0, -5.0)  # FENCE_RADIUS is 100 m: dropped, the last one is flown
    link.target(20.0, 0.0, -120.0)  # above FENCE_ALT_MAX: dropped too
    link.pump(12.0)
    assert link.ap.drone.position == pytest.approx((0.0, 20.0, 5.0), abs=1e-3)
    assert len(link.texts()) == texts  # silently


def test_guided_entered_in_flight_stops_and_holds(connect):
    link = connect()
    link.airborne_in_guided(5.0)
    link.target(40.0, 0.0, -5.0)
    link.pump(3.0)
    assert link.set_mode(GUIDED).result == ACCEPTED  # already GUIDED: nothing changes
    link.until(lambda: link.ap.drone.position[1] > 39.999, 15.0)
    assert link.set_mode(RTL).result == ACCEPTED
    link.until(lambda: link.ap.drone.position[1] < 30.0, 30.0)  # on its way home
    vx, vy, _ = link.ap.drone.velocity
    speed = math.hypot(vx, vy)
    assert speed > 4.0
    x0, y0, z0 = link.ap.drone.position
    ack = link.set_mode(GUIDED)
    assert ack.result == ACCEPTED
    link.pump(4.0)
    x1, y1, z1 = link.ap.drone.position
    assert link.ap.drone.velocity == (0.0, 0.0, 0.0)
    assert 0.0 < y0 - y1 < speed * speed / (2 * 2.7) + speed / 3.0  # within its braking distance
    assert (x1, z1) == pytest.approx((x0, z0), abs=1e-3)
    link.pump(6.0)
    assert link.ap.drone.position == (x1, y1, z1)  # and holds there
    assert link.ap.mode == "GUIDED"
    assert link.ap.copter.landed_state == IN_AIR


# -- landing and disarming ----------------------------------------------------------------------


def _landing(link: Link, start: float) -> tuple[float, float, float]:
    """(touchdown, landed, disarmed) times of a landing after ``start``."""
    samples = link.since(start)
    touchdown = next(s.t for s in samples if s.z == 0.0)
    landed = next(s.t for s in samples if s.landed_state == ON_GROUND)
    [disarmed] = [t for t in link.text_times("Disarming motors") if t >= start]
    return touchdown, landed, disarmed


def test_land_descends_where_it_is_and_disarms(connect):
    link = connect()
    link.airborne_in_guided(15.0)
    link.fly_to(10.0, 0.0, -15.0)
    ack = link.set_mode(LAND)
    assert ack.result == ACCEPTED
    start = link.ack_time(ack)
    link.pump(1.0)
    link.target(0.0, 0.0, -5.0)  # not GUIDED: ignored
    link.pump(40.0)
    assert link.ap.drone.position == pytest.approx((0.0, 10.0, 0.0), abs=1e-3)
    descent = [s for s in link.since(start) if s.z > 0.0]
    assert all(s.landed_state == LANDING for s in descent)
    high = [s.vz for s in descent if s.z > 10.5 and s.t > start + 1.5]
    assert high
    assert all(v == pytest.approx(-1.5, abs=1e-3) for v in high)  # WPNAV_SPEED_DN
    low = [s.vz for s in descent if 0.5 < s.z < 9.0]
    assert low
    assert all(v == pytest.approx(-0.5, abs=1e-3) for v in low)  # LAND_SPEED
    touchdown, landed, disarmed = _landing(link, start)
    assert landed - touchdown == pytest.approx(1.0, abs=DT + 1e-9)  # the land detector
    assert disarmed - landed == pytest.approx(SPOOL_TIME_S, abs=DT + 1e-9)  # at ground idle
    assert (INFO, "Disarming motors") in link.texts(since_s=start)
    assert not link.ap.armed
    assert all(s.landed_state == ON_GROUND for s in link.since(landed))
    assert not link.last("HEARTBEAT").base_mode & FLAG_SAFETY_ARMED

    high_speed = connect(params={"LAND_SPEED_HIGH": 100.0})
    high_speed.airborne_in_guided(15.0)
    start = high_speed.ap.time_s
    assert high_speed.command(CMD_NAV_LAND).result == ACCEPTED
    high_speed.pump(5.0)
    assert high_speed.ap.mode == "LAND"
    fast = [s.vz for s in high_speed.since(start + 1.5) if s.z > 10.5]
    assert fast
    assert all(v == pytest.approx(-1.0, abs=1e-3) for v in fast)

    floor = connect(params={"LAND_SPEED_HIGH": 30.0})  # never slower than LAND_SPEED
    floor.airborne_in_guided(15.0)
    start = floor.ap.time_s
    assert floor.set_mode(LAND).result == ACCEPTED
    floor.pump(5.0)
    slowest = [s.vz for s in floor.since(start + 1.5) if s.z > 10.5]
    assert slowest
    assert all(v == pytest.approx(-0.5, abs=1e-3) for v in slowest)

    on_ground = connect()  # armed on the ground: LAND disarms once the motors idle
    on_ground.ready_in_guided()
    arm = on_ground.arm()
    ack = on_ground.set_mode(LAND)
    on_ground.until(lambda: not on_ground.ap.armed, 5.0)
    [disarmed] = on_ground.text_times("Disarming motors")
    assert disarmed - on_ground.ack_time(arm) == pytest.approx(ARMING_DELAY_S, abs=2 * DT)
    on_ground.pump(3.0)
    ack, texts = on_ground.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: LAND mode not armable")])
    assert on_ground.set_mode(GUIDED).result == ACCEPTED
    assert on_ground.arm().result == ACCEPTED
    on_ground.pump(3.0)  # past the arming delay, at ground idle
    ack, texts = on_ground.exchange(CMD_DO_SET_MODE, FLAG_CUSTOM_MODE, LAND)
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Disarming motors")])  # at once

    paused = connect(params={"FS_GCS_ENABLE": 5.0})  # a failsafe's LAND hovers 4 s first
    paused.gcs_heartbeats = True
    paused.airborne_in_guided(5.0)
    paused.gcs_heartbeats = False
    paused.until(lambda: paused.ap.mode == "LAND", 7.0)
    assert paused.texts()[-1] == (WARNING, "GCS Failsafe")
    switched = paused.ap.time_s
    paused.pump(3.9)
    assert all(s.z == pytest.approx(5.0, abs=1e-9) for s in paused.since(switched))
    paused.pump(0.5)
    assert paused.ap.drone.position[2] < 5.0 - 1e-3
    paused.until(lambda: not paused.ap.armed, 20.0)


def test_an_armed_copter_that_never_takes_off_disarms_after_disarm_delay(connect):
    for mode in ("GUIDED", "LOITER"):
        link = connect()
        link.ready_in_guided()
        assert link.set_mode(MODES[mode]).result == ACCEPTED
        arm = link.arm()
        armed_at = link.ack_time(arm)
        link.pump_to(armed_at + 9.9)
        assert link.ap.armed
        link.pump(0.5)
        assert not link.ap.armed
        assert link.text_times("Disarming motors") == [pytest.approx(armed_at + 10.0,
                                                                     abs=2 * DT)]
        assert link.texts()[-1] == (INFO, "Disarming motors")
        beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
        assert not beat.base_mode & FLAG_SAFETY_ARMED

    never = connect(params={"DISARM_DELAY": 0.0})  # 0 disables it
    never.ready_in_guided()
    assert never.arm().result == ACCEPTED
    never.pump(20.0)
    assert never.ap.armed


def test_a_set_disarm_delay_takes_effect(connect):
    link = connect()
    link.ready_in_guided()
    link.param_set("DISARM_DELAY", 2.0)
    arm = link.arm()
    link.pump_to(link.ack_time(arm) + 1.9)
    assert link.ap.armed
    link.pump(0.2)
    assert not link.ap.armed


def test_disarm_in_the_air_is_refused_unless_forced(connect):
    link = connect()
    link.airborne_in_guided(5.0)
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 0)
    assert (ack.result, texts) == (FAILED, [])
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM)  # forces arming only
    assert (ack.result, texts) == (FAILED, [])
    assert link.ap.armed
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_DISARM)
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Disarming motors")])
    assert link.ap.copter.landed_state == ON_GROUND  # disarmed is landed
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert not beat.base_mode & FLAG_SAFETY_ARMED
    link.pump(5.0)
    assert link.ap.drone.position[2] == 0.0  # the motors stopped: it fell
    assert not link.ap.drone.armed
    ack, texts = link.exchange(CMD_COMPONENT_ARM_DISARM, 0)
    assert (ack.result, texts) == (ACCEPTED, [])  # already disarmed
    assert link.command(CMD_COMPONENT_ARM_DISARM, 2).result == UNSUPPORTED

    again = connect()  # armed again on the way down, the motors are on once it is down
    again.airborne_in_guided(5.0)
    assert again.command(CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_DISARM).result == ACCEPTED
    again.pump(0.5)
    assert again.arm().result == ACCEPTED
    again.until(lambda: again.ap.drone.position[2] == 0.0, 5.0)
    again.pump(0.5)
    assert again.ap.drone.armed
    assert again.takeoff(3.0).result == ACCEPTED
    again.until(lambda: again.ap.copter.landed_state == IN_AIR, 15.0)
    assert again.ap.drone.position[2] == pytest.approx(3.0, abs=0.03)

    ground = connect()
    ground.ready_in_guided()
    assert ground.arm().result == ACCEPTED
    ack, texts = ground.exchange(CMD_COMPONENT_ARM_DISARM, 0)  # landed: allowed
    assert (ack.result, texts) == (ACCEPTED, [(INFO, "Disarming motors")])


# -- RTL ----------------------------------------------------------------------------------------


def _rtl_return_altitude(connect: Callable[..., Link], north_m: float, altitude_m: float,
                         **params: float) -> float:
    link = connect(params=params)
    link.airborne_in_guided(altitude_m)
    link.fly_to(north_m, 0.0, -altitude_m)
    assert link.set_mode(RTL).result == ACCEPTED
    link.until(lambda: abs(link.ap.drone.position[1]) < 0.01, 60.0)
    return link.ap.drone.position[2]


def test_rtl_climbs_to_rtl_alt_first_then_returns_home_lands_and_disarms(connect):
    link = connect()
    link.airborne_in_guided(5.0)
    link.fly_to(10.0, 0.0, -5.0)
    link.stream(MSG_LOCAL_POSITION_NED, 200_000)
    ack = link.set_mode(RTL)
    assert ack.result == ACCEPTED
    start = link.ack_time(ack)
    link.pump(60.0)
    track = link.of_type("LOCAL_POSITION_NED", since_s=start)
    top = next(i for i, m in enumerate(track) if m.z < -14.9)
    assert track[top].x == pytest.approx(10.0, abs=0.2)  # climbed before it turned for home
    assert min(m.z for m in track) == pytest.approx(-15.0, abs=0.1)  # RTL_ALT is 1500 cm
    over_home = next(m for m in track[top:] if abs(m.x) < 0.1)
    assert over_home.z == pytest.approx(-15.0, abs=0.1)
    assert track[-1].z == pytest.approx(0.0, abs=0.1)
    samples = link.since(start)
    arrived = next(s.t for s in samples if math.hypot(s.x, s.y) < 0.1)  # reached
    landing = next(s.t for s in samples if s.landed_state == LANDING)
    assert landing - arrived == pytest.approx(5.0, abs=0.05)  # RTL_LOIT_TIME over home
    assert all(s.z == pytest.approx(15.0, abs=1e-6) for s in samples if arrived <= s.t <= landing)
    assert all(s.landed_state == IN_AIR for s in samples if s.t < landing)
    assert all(s.landed_state == LANDING for s in samples if s.t >= landing and s.z > 0.0)
    touchdown, landed, disarmed = _landing(link, start)
    assert landed - touchdown == pytest.approx(1.0, abs=DT + 1e-9)
    assert disarmed - landed == pytest.approx(SPOOL_TIME_S, abs=DT + 1e-9)
    assert link.ap.drone.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
    assert not link.ap.armed
    beat = link.last("HEARTBEAT")
    assert beat.custom_mode == RTL
    assert not beat.base_mode & FLAG_SAFETY_ARMED

    # The return altitude: RTL_ALT, at least RTL_CLIMB_MIN higher, within the cone and under
    # the fence's ceiling less its margin, and never lower than it is.
    assert _rtl_return_altitude(connect, 2.0, 5.0) == pytest.approx(6.0, abs=1e-3)  # cone
    assert _rtl_return_altitude(connect, 2.0, 5.0, RTL_CONE_SLOPE=0.0) == pytest.approx(
        15.0, abs=1e-3)
    assert _rtl_return_altitude(connect, 2.0, 5.0, RTL_CLIMB_MIN=300.0) == pytest.approx(
        8.0, abs=1e-3)
    assert _rtl_return_altitude(connect, 10.0, 5.0, RTL_ALT=2500.0) == pytest.approx(
        25.0, abs=1e-3)
    assert _rtl_return_altitude(connect, 10.0, 5.0, FENCE_ALT_MAX=12.0) == pytest.approx(
        10.0, abs=1e-3)
    assert _rtl_return_altitude(connect, 10.0, 20.0) == pytest.approx(20.0, abs=1e-3)

    slow = connect(params={"RTL_SPEED": 200.0, "RTL_ALT_FINAL": 300.0})
    slow.airborne_in_guided(15.0)
    slow.fly_to(20.0, 0.0, -15.0)
    start = slow.ap.time_s
    assert slow.command(CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED
    slow.pump(40.0)
    assert 1.95 < max(math.hypot(s.vx, s.vy) for s in slow.since(start)) <= 2.0 + 1e-9
    assert slow.ap.drone.position == pytest.approx((0.0, 0.0, 3.0), abs=1e-3)  # RTL_ALT_FINAL
    assert slow.ap.armed

    moving = connect()  # entered on the way somewhere, it climbs where it can stop
    moving.airborne_in_guided(5.0)
    moving.target(40.0, 0.0, -5.0)
    moving.until(lambda: moving.ap.drone.position[1] > 10.0, 10.0)
    speed = math.hypot(*moving.ap.drone.velocity[:2])
    north = moving.ap.drone.position[1]
    assert moving.set_mode(RTL).result == ACCEPTED
    moving.until(lambda: moving.ap.drone.position[2] > 14.999, 15.0)
    turned = max(s.y for s in moving.samples)
    assert north < turned < north + speed * speed / (2 * 2.7) + speed / 3.0

    ground = connect()  # entered on the ground, it stays there
    ground.ready_in_guided()
    arm = ground.arm()
    assert ground.set_mode(RTL).result == ACCEPTED
    ground.pump(12.0)
    assert all(s.z == 0.0 for s in ground.samples)
    assert ground.text_times("Disarming motors") == [pytest.approx(ground.ack_time(arm) + 10.0,
                                                                   abs=2 * DT)]


# -- failsafes and the fence ---------------------------------------------------------------------


def test_the_gcs_failsafe_returns_home_when_the_gcs_heartbeats_stop(connect):
    link = connect()
    link.gcs_heartbeats = True  # from the GCS's system id, 255 (MAV_GCS_SYSID)
    link.every_step.append(lambda: link.heartbeat(1, 191, kind=_MAV.MAV_TYPE_ONBOARD_CONTROLLER))
    link.airborne_in_guided(5.0)
    link.pump(6.0)
    assert link.ap.mode == "GUIDED"
    link.gcs_heartbeats = False  # the companion's heartbeats go on: they do not count
    last_beat = link.last_gcs_beat_s
    link.until(lambda: link.ap.mode != "GUIDED", 6.0)
    assert 5.0 < link.ap.time_s - last_beat <= 5.0 + 1 / 3 + 2 * DT  # FS_GCS_TIMEOUT, at 3 Hz
    assert link.ap.mode == "RTL"
    assert link.texts()[-1] == (WARNING, "GCS Failsafe")
    beat = link.pump_until(lambda m: m.get_type() == "HEARTBEAT", 1.1)
    assert (beat.custom_mode, beat.system_status) == (RTL, STATE_CRITICAL)
    link.gcs_heartbeats = True
    link.until(lambda: not link.ap.copter.gcs_failsafe, 1.0)
    assert link.texts()[-1] == (WARNING, "GCS Failsafe Cleared")
    assert link.ap.mode == "RTL"  # it goes on home

    companion = connect()  # a companion's heartbeats never start it
    companion.every_step.append(lambda: companion.heartbeat(1, 191))
    companion.pump(2.0)
    companion.every_step.clear()
    companion.every_step.append(lambda: companion.heartbeat(2, 1))
    companion.airborne_in_guided(5.0)
    companion.every_step.clear()
    companion.pump(10.0)
    assert companion.ap.mode == "GUIDED"
    assert not [text for _, text in companion.texts() if "Failsafe" in text]

    other = connect(params={"MAV_GCS_SYSID": 42.0})  # only MAV_GCS_SYSID's count
    other.gcs_heartbeats = True
    other.airborne_in_guided(5.0)
    other.gcs_heartbeats = False
    other.pump(8.0)
    assert other.ap.mode == "GUIDED"
    other.gcs_system = 42
    other.gcs_heartbeats = True
    other.pump(2.0)
    other.gcs_heartbeats = False
    other.until(lambda: other.ap.mode == "RTL", 7.0)

    brake = connect(params={"FS_GCS_ENABLE": 7.0})  # Brake, else Land
    brake.gcs_heartbeats = True
    brake.airborne_in_guided(5.0)
    brake.gcs_heartbeats = False
    brake.until(lambda: brake.ap.copter.gcs_failsafe, 7.0)
    assert (brake.ap.mode, brake.texts()[-1]) == ("BRAKE", (WARNING, "GCS Failsafe"))

    pilot = connect()  # in a pilot's mode (FS_OPTIONS bit 4) it only says so
    pilot.gcs_heartbeats = True
    pilot.airborne_in_guided(5.0)
    assert pilot.set_mode(LOITER).result == ACCEPTED
    pilot.gcs_heartbeats = False
    pilot.until(lambda: pilot.ap.copter.gcs_failsafe, 7.0)
    assert pilot.texts()[-1] == (WARNING, "GCS Failsafe - Continuing Pilot Control")
    pilot.pump(3.0)
    assert pilot.ap.mode == "LOITER"

    ground = connect()  # armed on the ground it disarms
    ground.gcs_heartbeats = True
    ground.ready_in_guided()
    assert ground.arm().result == ACCEPTED
    ground.gcs_heartbeats = False
    ground.until(lambda: ground.ap.copter.gcs_failsafe, 7.0)
    assert not ground.ap.armed
    assert ground.texts()[-2:] == [(INFO, "Disarming motors"),
                                   (WARNING, "GCS Failsafe - Disarming")]
    ack, texts = ground.exchange(CMD_COMPONENT_ARM_DISARM, 1)  # the failsafe is on
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: GCS failsafe on")])


def test_a_fence_breach_returns_home_and_arming_outside_it_is_refused(connect):
    link = connect()  # FENCE_ENABLE 1, a 100 m circle, a 100 m ceiling, FENCE_ACTION 1: RTL
    link.airborne_in_guided(5.0)
    link.fly_to(60.0, 0.0, -5.0)
    assert link.ap.operator_mode("LOITER")
    assert link.set_mode(GUIDED).result == ACCEPTED  # no breach: no recovery period
    start = link.ap.time_s
    link.param_set("FENCE_RADIUS", 50.0)
    link.until(lambda: link.ap.mode != "GUIDED", 0.2)
    assert link.ap.mode == "RTL"
    assert link.texts(since_s=start) == [(NOTICE, "Circle breached"),
                                         (INFO, "Manual recovery started")]
    # The mode change during the breach ignores new breaches for 10 s.
    link.param_set("FENCE_ALT_MAX", 4.0)
    link.pump(8.0)
    assert link.ap.mode == "RTL"
    assert not [text for _, text in link.texts(since_s=start) if "Max Alt" in text]
    link.until(lambda: not link.ap.armed, 90.0)
    assert link.ap.drone.position == pytest.approx((0.0, 0.0, 0.0), abs=1e-3)
    assert (NOTICE, "Fence breach cleared") in link.texts(since_s=start)

    for action, mode in ((2, "LAND"), (4, "BRAKE"), (0, "GUIDED")):
        other = connect(params={"FENCE_ACTION": float(action)})
        other.airborne_in_guided(5.0)
        other.fly_to(60.0, 0.0, -5.0)
        other.param_set("FENCE_RADIUS", 50.0)
        other.pump(0.5)
        assert other.ap.mode == mode, action
        assert (NOTICE, "Circle breached") in other.texts()

    landed = connect()  # armed on the ground, a breach disarms without a word
    landed.ready_in_guided()
    assert landed.arm().result == ACCEPTED
    landed.pump(0.1)
    start = landed.ap.time_s
    landed.param_set("FENCE_ALT_MAX", 0.0)
    landed.pump(0.2)
    assert not landed.ap.armed
    assert landed.texts(since_s=start) == [(INFO, "Disarming motors")]

    outside = connect()  # landed outside the fence: arming is refused
    outside.airborne_in_guided(5.0)
    outside.fly_to(60.0, 0.0, -5.0)
    assert outside.set_mode(LAND).result == ACCEPTED
    outside.until(lambda: not outside.ap.armed, 30.0)
    outside.param_set("FENCE_RADIUS", 50.0)
    assert outside.set_mode(GUIDED).result == ACCEPTED
    ack, texts = outside.exchange(CMD_COMPONENT_ARM_DISARM, 1)
    assert (ack.result, texts) == (FAILED, [(CRITICAL, "Arm: Vehicle breaching Circle")])
    outside.param_set("FENCE_RADIUS", 100.0)
    assert outside.arm().result == ACCEPTED


# -- the parameter protocol -----------------------------------------------------------------------


def test_params_are_read_by_name_and_index_listed_and_set(connect):
    link = connect(params={"RTL_ALT": 2000.0})
    link.pump(0.1)
    count = len(ARDUCOPTER_DEFAULTS)
    link.client.mav.param_request_read_send(1, 1, b"RTL_ALT", -1)
    by_name = link.pump_until(lambda m: m.get_type() == "PARAM_VALUE", 1.0)
    assert (by_name.param_id, by_name.param_value) == ("RTL_ALT", 2000.0)
    assert by_name.param_count == count
    assert by_name.param_type == _MAV.MAV_PARAM_TYPE_REAL32
    link.client.mav.param_request_read_send(1, 1, b"", by_name.param_index)
    by_index = link.pump_until(lambda m: m.get_type() == "PARAM_VALUE", 1.0)
    assert (by_index.param_id, by_index.param_index) == ("RTL_ALT", by_name.param_index)
    link.client.mav.param_request_read_send(1, 1, b"SYSID_MYGCS", -1)  # gone in 4.7
    link.pump(0.2)
    assert len(link.of_type("PARAM_VALUE")) == 2

    link.client.mav.param_request_list_send(1, 1)
    link.pump(0.1)
    listed = link.of_type("PARAM_VALUE")[2:]
    assert sorted(m.param_index for m in listed) == list(range(count))
    assert [m.param_id for m in listed] == sorted(m.param_id for m in listed)
    values = {m.param_id: m.param_value for m in listed}
    assert values["RTL_ALT"] == 2000.0
    for name, default in {"FS_GCS_ENABLE": 1, "FS_THR_ENABLE": 1, "FS_EKF_ACTION": 1,
                          "BATT_FS_LOW_ACT": 2, "BATT_FS_CRT_ACT": 1, "FENCE_ENABLE": 1,
                          "FENCE_TYPE": 7, "FENCE_RADIUS": 100, "FENCE_ALT_MAX": 100,
                          "FENCE_ACTION": 1, "WPNAV_SPEED": 500, "DISARM_DELAY": 10,
                          "ARMING_CHECK": 1, "MAV_GCS_SYSID": 255, "MOT_SPOOL_TIME": 0.5,
                          "RTL_CONE_SLOPE": 3}.items():
        assert values[name] == default, name
    assert "SYSID_MYGCS" not in values

    link.client.mav.param_set_send(1, 1, b"DISARM_DELAY", 3.0, _MAV.MAV_PARAM_TYPE_REAL32)
    echo = link.pump_until(lambda m: m.get_type() == "PARAM_VALUE", 1.0)
    assert (echo.param_id, echo.param_value, echo.param_count) == ("DISARM_DELAY", 3.0, count)
    assert link.ap.params["DISARM_DELAY"] == 3.0
    link.client.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 3.0, _MAV.MAV_PARAM_TYPE_REAL32)
    link.pump(0.2)
    assert link.of_type("PARAM_VALUE")[-1] is echo  # unknown: no answer


def test_an_unknown_command_is_acknowledged_unsupported(connect):
    link = connect()
    link.pump(0.1)
    assert link.command(CMD_DO_CHANGE_SPEED, 1, 3.0).result == UNSUPPORTED
    assert link.command(31999).result == UNSUPPORTED


def test_malformed_commands_are_answered_not_fatal(connect):
    link = connect()
    link.pump(0.1)
    nan = math.nan
    assert link.command(CMD_DO_SET_MODE, 1, nan).result == FAILED  # no such mode
    assert link.command(CMD_COMPONENT_ARM_DISARM, nan).result == UNSUPPORTED
    assert link.command(CMD_SET_MESSAGE_INTERVAL, nan, 100_000).result == DENIED
    assert link.command(CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE, nan).result == DENIED
    assert link.command(CMD_REQUEST_MESSAGE, nan).result == FAILED
    assert link.command(CMD_NAV_TAKEOFF, *[0] * 6, nan).result == FAILED
    link.target(nan, 0.0, -5.0)
    link.pump(0.1)
    assert link.set_mode(GUIDED).result == ACCEPTED  # still answering
    link.target(nan, 0.0, -5.0)
    link.pump(0.1)
    assert link.ap.drone.position == (0.0, 0.0, 0.0)


# -- sockets --------------------------------------------------------------------------------------


def test_a_new_tcp_peer_is_served_after_the_first_hangs_up(connect):
    link = connect()
    link.pump(1.5)
    assert link.of_type("HEARTBEAT")
    link.client.close()
    for _ in range(25):  # it notices the hang-up and listens again
        link.ap.step(DT)
    link.client = mavutil.mavlink_connection(f"tcp:127.0.0.1:{link.ap.port}",
                                             source_system=255)
    link.pump(2.1)
    assert len(link.of_type("HEARTBEAT", since_s=2.0)) >= 2
    assert link.set_mode(GUIDED).result == ACCEPTED


def test_the_console_banner_precedes_the_first_mavlink_frame():
    with SimAutopilot("tcpin:127.0.0.1:0", console_banner=BANNER) as ap, \
            socket.create_connection(("127.0.0.1", ap.port), timeout=1.0) as raw:
        for _ in range(3):
            ap.step(DT)
        data = b""
        while len(data) < len(BANNER) + 1:
            data += raw.recv(4096)
        assert data.startswith(BANNER)
        assert data[len(BANNER)] == 0xFD  # MAVLink 2's start-of-frame


def test_pymavlink_parses_the_heartbeats_after_the_banner(connect):
    link = connect(console_banner=BANNER)
    link.pump(3.0)
    beats = link.of_type("HEARTBEAT")
    assert len(beats) >= 3
    assert all(b.autopilot == _MAV.MAV_AUTOPILOT_ARDUPILOTMEGA for b in beats)


def _free_port(kind: socket.SocketKind = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_the_module_docstring_example_runs():
    import alligatr.sim.autopilot as module

    assert module.__doc__ is not None
    lines = []
    for line in module.__doc__.split("Example::\n", 1)[1].splitlines():
        if line and not line.startswith("    "):
            break  # the indented block ends at the first line of prose
        lines.append(line)
    code = textwrap.dedent("\n".join(lines)).replace("5760", str(_free_port()))
    scope: dict[str, Any] = {}
    exec(compile(code, "<docstring example>", "exec"), scope)
    assert scope["heartbeat"] is not None
    assert scope["heartbeat"].autopilot == _MAV.MAV_AUTOPILOT_ARDUPILOTMEGA


def _fly_script(link: Link) -> list[tuple[int, float, float, float]]:
    link.stream(MSG_LOCAL_POSITION_NED, 100_000)
    link.airborne_in_guided(4.0)
    link.target(6.0, -3.0, -4.0)
    link.pump(5.0)
    return [(m.time_boot_ms, m.x, m.y, m.z) for m in link.of_type("LOCAL_POSITION_NED")]


def test_one_seed_flown_alike_gives_the_same_local_positions(connect):
    first = _fly_script(connect(seed=7))
    second = _fly_script(connect(seed=7))
    other = _fly_script(connect(seed=8))
    assert len(first) > 50
    assert first == second
    assert [p[0] for p in other] == [p[0] for p in first]
    assert other != first  # the seed is what decides the noise


def test_udpin_answers_the_peer_it_heard_from():
    with SimAutopilot("udpin:127.0.0.1:0") as ap:
        client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ap.port}", source_system=255)
        try:
            client.mav.heartbeat_send(6, 8, 0, 0, 0)
            client.mav.command_long_send(1, 1, CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
            got = []
            for _ in range(60):
                ap.step(DT)
                while (msg := client.recv_match(blocking=False)) is not None:
                    got.append(msg)
            kinds = [m.get_type() for m in got]
            assert kinds.count("HEARTBEAT") >= 2  # the 1 Hz ones and the mode change's
            [ack] = [m for m in got if m.get_type() == "COMMAND_ACK"]
            assert (ack.command, ack.result) == (CMD_DO_SET_MODE, ACCEPTED)
            assert ack.target_system == 255
        finally:
            client.close()


def test_the_ground_station_link_is_routed_as_ardupilot_routes():
    port = _free_port(socket.SOCK_DGRAM)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                     source_component=190)
    with SimAutopilot("tcpin:127.0.0.1:0", gcs=f"udpout:127.0.0.1:{port}") as ap:
        companion = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ap.port}", source_system=1,
                                               source_component=191)
        heard: dict[str, list[Any]] = {"gcs": [], "companion": []}

        def pump(seconds: float) -> None:
            for _ in range(round(seconds / DT)):
                ap.step(DT)
                for name, conn in (("gcs", gcs), ("companion", companion)):
                    while (msg := conn.recv_match(blocking=False)) is not None:
                        if msg.get_type() != "BAD_DATA":
                            heard[name].append(msg)

        try:
            pump(0.5)
            [beat] = [m for m in heard["gcs"] if m.get_type() == "HEARTBEAT"]
            assert (beat.get_srcSystem(), beat.get_srcComponent()) == (1, 1)
            companion.mav.statustext_send(INFO, b"alligatr: ready")  # no target: routed on
            gcs.mav.command_long_send(1, 1, CMD_DO_SET_MODE, 0, 1, 42, 0, 0, 0, 0, 0)
            gcs.mav.command_long_send(1, 191, 31010, 0, 0, 0, 0, 0, 0, 0, 0)  # the companion's
            pump(0.2)
            texts = [(m.get_srcComponent(), m.text) for m in heard["gcs"]
                     if m.get_type() == "STATUSTEXT"]
            assert (191, "alligatr: ready") in texts
            assert (1, "No such mode 42") in texts  # the autopilot's texts reach it too
            assert (1, "No such mode 42") in [(m.get_srcComponent(), m.text)
                                              for m in heard["companion"]
                                              if m.get_type() == "STATUSTEXT"]
            [ack] = [m for m in heard["gcs"] if m.get_type() == "COMMAND_ACK"]
            assert (ack.command, ack.result, ack.target_system) == (CMD_DO_SET_MODE, FAILED, 255)
            assert [m for m in heard["companion"] if m.get_type() == "COMMAND_ACK"] == []
            [routed] = [m for m in heard["companion"] if m.get_type() == "COMMAND_LONG"]
            assert (routed.command, routed.target_component) == (31010, 191)
        finally:
            companion.close()
            gcs.close()


def test_the_background_thread_serves_a_blocking_client_at_the_asked_speed():
    with SimAutopilot("tcpin:127.0.0.1:0", ekf_ready_s=0.5, imu_settle_s=0.5) as ap:
        client = mavutil.mavlink_connection(f"tcp:127.0.0.1:{ap.port}", source_system=255)
        try:
            started = time.monotonic()
            ap.start(speed=10.0)
            assert client.wait_heartbeat(timeout=1.0) is not None

            def ack_of(command: int, *params: float) -> Any:
                p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
                client.mav.command_long_send(1, 1, command, 0, *p)
                return client.recv_match(type="COMMAND_ACK", blocking=True, timeout=2.0,
                                         condition=f"COMMAND_ACK.command=={command}")

            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                text = client.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
                if text is not None and text.text == "EKF3 IMU0 is using GPS":
                    break
            else:
                pytest.fail("the EKF did not use GPS within 3 s (30 s simulated)")
            assert ack_of(CMD_SET_MESSAGE_INTERVAL, MSG_LOCAL_POSITION_NED, 50_000).result == 0
            assert ack_of(CMD_DO_SET_MODE, 1, GUIDED).result == ACCEPTED
            assert ack_of(CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
            assert ack_of(CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0).result == ACCEPTED
            with pytest.raises(RuntimeError, match="background"):
                ap.step(DT)  # one driver at a time
            deadline = time.monotonic() + 4.0
            while time.monotonic() < deadline:
                msg = client.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
                if msg is not None and msg.z < -2.9:
                    break
            else:
                pytest.fail("the takeoff did not reach 3 m within 4 s (40 s simulated)")
            ap.stop()
            wall = time.monotonic() - started
            simulated = ap.time_s
            assert simulated <= 10.0 * wall + 0.1  # paced: never ahead of 10x real time
            assert ap.drone.position[2] > 2.8  # the truth, under the report's 2 cm noise
            time.sleep(0.05)
            assert ap.time_s == simulated  # stopped means stopped
            ap.step(DT)  # and it can be stepped by hand again
            assert ap.time_s == pytest.approx(simulated + DT)
        finally:
            client.close()


# -- the pre-arm check's parameters ----------------------------------------------------------


@pytest.fixture(scope="module")
def alligatr_mission() -> Mission:
    return load(Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml")


def _read_preflight_parameters(link: Link) -> tuple[dict[str, float | None], float]:
    """Read PARAMETERS as the vehicle does: a reader thread consumes every message."""
    arrived: dict[str, float] = {}
    news = threading.Condition()
    stop = threading.Event()

    def reader() -> None:
        while not stop.is_set():
            msg = link.client.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if msg is not None:
                with news:
                    arrived[msg.param_id] = msg.param_value
                    news.notify_all()

    def send(name: str) -> None:
        link.client.mav.param_request_read_send(1, 1, name.encode("ascii"), -1)

    def wait_value(name: str, timeout_s: float) -> float | None:
        with news:
            news.wait_for(lambda: name in arrived, timeout=timeout_s)
            return arrived.get(name)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    link.ap.start(speed=1.0)
    try:
        started = time.monotonic()
        values = read_parameters(send, wait_value, PARAMETERS, timeout_s=0.5, retries=2)
        return values, time.monotonic() - started
    finally:
        stop.set()
        thread.join()
        link.ap.stop()


def test_the_tables_hold_every_preflight_parameter_and_only_arducopter_s_names():
    assert set(PARAMETERS) <= set(ARDUCOPTER_DEFAULTS)
    assert set(FIELD_READY) <= set(ARDUCOPTER_DEFAULTS)  # param_count stays the table's size
    assert {"ARMING_CHECK", "MAV_GCS_SYSID", "MOT_SPOOL_TIME", "RTL_CONE_SLOPE"} <= set(
        ARDUCOPTER_DEFAULTS)
    assert "SYSID_MYGCS" not in ARDUCOPTER_DEFAULTS  # renamed MAV_GCS_SYSID in 4.7
    assert all(0 < len(name) <= 16 for name in ARDUCOPTER_DEFAULTS)


def test_arducopter_s_defaults_are_refused_and_the_field_ready_set_passes(alligatr_mission):
    refused = {f.parameter for f in check(ARDUCOPTER_DEFAULTS, alligatr_mission)
               if f.severity == "refuse"}
    assert refused == {"FS_GCS_ENABLE", "BATT_FS_LOW_ACT", "FENCE_ENABLE"}
    assert check({**ARDUCOPTER_DEFAULTS, **FIELD_READY}, alligatr_mission) == []


def test_the_preflight_parameters_read_over_tcp_pass_for_the_alligatr_mission(
        connect, alligatr_mission):
    link = connect()
    values, elapsed_s = _read_preflight_parameters(link)
    table = link.ap.params
    assert values == {name: pytest.approx(table[name], rel=1e-6) for name in PARAMETERS}
    assert check(values, alligatr_mission) == []
    assert elapsed_s < 1.0


def test_a_simulated_autopilot_without_the_gcs_failsafe_is_refused(connect, alligatr_mission):
    link = connect(params={"FS_GCS_ENABLE": 0})
    values, _ = _read_preflight_parameters(link)
    assert values["FS_GCS_ENABLE"] == 0.0
    findings = check(values, alligatr_mission)
    assert [(f.parameter, f.severity) for f in findings] == [("FS_GCS_ENABLE", "refuse")]
    assert describe(findings).startswith("refuse: FS_GCS_ENABLE is 0: no ground-station")


def test_the_autopilot_command_boots_with_the_parameters_it_is_given() -> None:
    with socket.socket() as probe:  # a free port
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with subprocess.Popen(
            [sys.executable, "-m", "alligatr.cli", "autopilot", "--listen",
             f"tcpin:127.0.0.1:{port}", "--param", "fs_gcs_timeout=7", "--param",
             "DISARM_DELAY=3.5"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, preexec_fn=default_signals) as server:
        try:
            assert server.stdout is not None
            server.stdout.readline()  # listening
            link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255)
            try:
                assert link.wait_heartbeat(timeout=20) is not None
                got = {}
                for name in ("FS_GCS_TIMEOUT", "DISARM_DELAY", "FS_GCS_ENABLE"):
                    link.mav.param_request_read_send(1, 1, name.encode(), -1)
                    msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=20)
                    assert msg is not None
                    got[msg.param_id] = msg.param_value
            finally:
                link.close()
        finally:
            stop(server)
    # Given values, and the field-ready set's for the rest (the ground-station failsafe on).
    assert got == {"FS_GCS_TIMEOUT": 7.0, "DISARM_DELAY": 3.5, "FS_GCS_ENABLE": 1.0}
