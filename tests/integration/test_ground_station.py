"""A ground station on the simulated autopilot's second link: telemetry and operator commands.

The topology of a real flight: the ground station (system 255) talks to the autopilot over its
telemetry radio, the companion computer (component 191) over a serial port, and the autopilot
routes between them. Here the ground station is a plain pymavlink connection on the
:class:`~alligatr.sim.autopilot.SimAutopilot`'s ``gcs`` link; it sees only what crossed the
autopilot, as QGroundControl or MAVProxy would.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from alligatr.engine.core import Decision
from alligatr.operator import Record
from alligatr.run import Callbacks, Run, RunOptions
from alligatr.sim.autopilot import SimAutopilot
from alligatr.validation import load

MISSION = load(Path(__file__).resolve().parents[2] / "missions" / "alligatr.yaml")
_MAV = mavutil.mavlink
SPEED = 20.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class GroundStation:
    """A ground station: sends commands to the companion, keeps what it hears."""

    conn: Any
    texts: list[str] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)
    acks: list[tuple[int, int, int, int]] = field(default_factory=list)
    heartbeats: set[tuple[int, int]] = field(default_factory=set)
    stop: threading.Event = field(default_factory=threading.Event)

    def listen(self) -> None:
        while not self.stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.texts.append(msg.text)
            elif kind == "NAMED_VALUE_FLOAT":
                self.values.setdefault(msg.name, []).append(msg.value)
            elif kind == "COMMAND_ACK":
                self.acks.append((msg.command, msg.result, msg.target_system,
                                  msg.target_component))
            elif kind == "HEARTBEAT":
                self.heartbeats.add((msg.get_srcSystem(), msg.get_srcComponent()))

    def command(self, command: int, param1: float = 0.0, component: int = 191,
                param2: float = 0.0) -> None:
        self.conn.mav.command_long_send(1, component, command, 0, param1, param2, 0, 0, 0, 0,
                                        0)


@pytest.fixture
def setup() -> Iterator[tuple[SimAutopilot, GroundStation, list[tuple[float, str]]]]:
    port = _free_udp_port()
    gcs = GroundStation(mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}",
                                                   source_system=255, source_component=190))
    ap = SimAutopilot("tcpin:127.0.0.1:0", ekf_ready_s=1.0, gcs=f"udpout:127.0.0.1:{port}")
    targets: list[tuple[float, str]] = []
    handle = ap._handle_position_target

    def noting(msg: Any) -> None:
        targets.append((ap.time_s, ap.mode))
        handle(msg)
    ap._handle_position_target = noting  # type: ignore[method-assign]
    listener = threading.Thread(target=gcs.listen, daemon=True)
    listener.start()
    ap.start(speed=SPEED)
    yield ap, gcs, targets
    gcs.stop.set()
    listener.join()
    ap.stop()
    ap.close()
    gcs.conn.close()


def test_a_ground_station_sees_the_mission_and_commands_it(
        setup: tuple[SimAutopilot, GroundStation, list[tuple[float, str]]]) -> None:
    ap, gcs, targets = setup
    marks: dict[str, float] = {}
    records: list[Record] = []

    def on_tick(decision: Decision, run: Run) -> None:
        now, phase = ap.time_s, run.engine.phase
        step = len(marks)
        if step == 0 and phase == "search":
            gcs.command(_MAV.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)  # hover
            gcs.command(31010)  # a command the companion does not know
            marks["hover"] = now
        elif step == 1 and now > marks["hover"] + 6.0:
            gcs.command(_MAV.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)  # continue
            marks["continue"] = now
        elif step == 2 and phase == "coarse":
            gcs.command(_MAV.MAV_CMD_NAV_GUIDED_ENABLE, 0.0)  # manual
            marks["manual"] = now
        elif step == 3 and now > marks["manual"] + 5.0:
            # the pilot gives it back: GUIDED on the autopilot, then resume on the companion
            gcs.command(_MAV.MAV_CMD_DO_SET_MODE, _MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1,
                        param2=4)
            marks["guided"] = now
        elif step == 4 and now > marks["guided"] + 2.0:
            gcs.command(_MAV.MAV_CMD_NAV_GUIDED_ENABLE, 1.0)  # resume
            marks["resume"] = now
        elif step == 5 and now > marks["resume"] + 5.0:
            gcs.command(_MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)  # abort
            marks["abort"] = now

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": f"tcp:127.0.0.1:{ap.port}"}),
        observers=[Callbacks(on_tick=on_tick, on_operator=records.append)])
    result = run.run()
    time.sleep(0.3)  # the last acknowledgements and texts on their way

    assert list(marks) == ["hover", "continue", "manual", "guided", "resume", "abort"]
    # Every command was carried out, recorded with its source, and acknowledged to the
    # station that sent it; the unknown one was answered UNSUPPORTED.
    assert [(r.command, r.accepted, r.source) for r in records] == [
        (c, True, "gcs 255/190") for c in ("hover", "resume", "manual", "resume", "abort")]
    ours = [(c, res) for c, res, ts, tc in gcs.acks if (ts, tc) == (255, 190)]
    assert (31010, _MAV.MAV_RESULT_UNSUPPORTED) in ours
    for command in (_MAV.MAV_CMD_DO_PAUSE_CONTINUE, _MAV.MAV_CMD_NAV_GUIDED_ENABLE,
                    _MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH):
        assert (command, _MAV.MAV_RESULT_ACCEPTED) in ours
    # What each did to the copter: nothing from the companion while it was not in GUIDED
    # (beyond the moment of the switch), then RTL flew it home and it landed.
    assert not [t for t, mode in targets if mode != "GUIDED" and not (
        marks["manual"] <= t <= marks["manual"] + 0.5)]
    assert not [t for t, _ in targets if marks["manual"] + 0.5 < t < marks["resume"]]
    assert any(t > marks["resume"] for t, _ in targets)
    assert result.aborted
    assert result.reason.startswith("aborted by the operator in ")
    assert not ap.armed
    x, y, _ = ap.drone.position
    assert abs(x) < 1.0
    assert abs(y) < 1.0  # the pad: the autopilot's home
    # The ground station saw it all as text, without any special software...
    assert any(t.startswith("alligatr: takeoff -> search") for t in gcs.texts), gcs.texts
    assert any(t.startswith("alligatr: hover done: holding") for t in gcs.texts)
    assert any(t.startswith("alligatr: abort done: the autop") for t in gcs.texts)
    # ... and as named values: the phase, the focus, each target's data.
    phases = list(MISSION.phases)
    seen = {phases[int(v)] for v in gcs.values["phase"]}
    assert {"takeoff", "search", "coarse"} <= seen
    # The focus is a target's number (1 rgv_a, 2 rgv_b), whose coarse data grew.
    focus = max(gcs.values["focus"])
    assert focus in (1.0, 2.0)
    assert max(gcs.values[f"t{int(focus)}_coarse"]) > 0.0
    assert {"hover", "elapsed", "joint", "t2_fine"} <= set(gcs.values)
    assert max(gcs.values["hover"]) == 1.0
    # The companion's heartbeat crossed the autopilot too: the station knows it is there.
    assert (1, 191) in gcs.heartbeats


def test_with_wait_start_the_copter_arms_only_on_the_ground_stations_start(
        setup: tuple[SimAutopilot, GroundStation, list[tuple[float, str]]]) -> None:
    ap, gcs, _ = setup
    seen: dict[str, bool] = {}
    records: list[Record] = []

    def operator() -> None:
        time.sleep(1.5)
        seen["armed_before_start"] = ap.armed
        gcs.command(_MAV.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)  # hover: nothing to hold yet
        gcs.command(_MAV.MAV_CMD_MISSION_START)
    threading.Thread(target=operator, daemon=True).start()

    def on_tick(decision: Decision, run: Run) -> None:
        if run.engine.phase == "search" and "abort" not in seen:
            seen["abort"] = True
            gcs.command(_MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", wait_start=True,
                                  vehicle_params={"connect": f"tcp:127.0.0.1:{ap.port}"}),
              observers=[Callbacks(on_tick=on_tick, on_operator=records.append)])
    result = run.run()
    time.sleep(0.3)

    assert seen["armed_before_start"] is False
    assert [(r.command, r.accepted) for r in records] == [
        ("hover", False), ("start", True), ("abort", True)]
    assert records[0].outcome == "waiting for start: nothing is flying yet"
    ours = [(c, res) for c, res, ts, tc in gcs.acks if (ts, tc) == (255, 190)]
    assert (_MAV.MAV_CMD_DO_PAUSE_CONTINUE, _MAV.MAV_RESULT_DENIED) in ours
    assert (_MAV.MAV_CMD_MISSION_START, _MAV.MAV_RESULT_ACCEPTED) in ours
    assert any(t.startswith("alligatr: alligatr ready: send start") for t in gcs.texts)
    assert result.aborted
    assert not ap.armed  # landed on the pad by RTL and disarmed


def test_pause_and_continue_sent_together_are_both_carried_out_and_answered(
        setup: tuple[SimAutopilot, GroundStation, list[tuple[float, str]]]) -> None:
    ap, gcs, _ = setup
    marks: dict[str, float] = {}
    records: list[Record] = []

    def on_tick(decision: Decision, run: Run) -> None:
        if "sent" not in marks and run.engine.phase == "search":
            gcs.command(_MAV.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)
            gcs.command(_MAV.MAV_CMD_DO_PAUSE_CONTINUE, 1.0)  # the same command id, param1 1
            marks["sent"] = ap.time_s
        elif "sent" in marks and "abort" not in marks and ap.time_s > marks["sent"] + 3.0:
            gcs.command(_MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            marks["abort"] = ap.time_s

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": f"tcp:127.0.0.1:{ap.port}"}),
        observers=[Callbacks(on_tick=on_tick, on_operator=records.append)])
    run.run()
    time.sleep(0.3)
    assert [(r.command, r.accepted) for r in records] == [
        ("hover", True), ("resume", True), ("abort", True)]
    ours = [(c, res) for c, res, ts, tc in gcs.acks if (ts, tc) == (255, 190)]
    assert ours.count((_MAV.MAV_CMD_DO_PAUSE_CONTINUE, _MAV.MAV_RESULT_ACCEPTED)) == 2
