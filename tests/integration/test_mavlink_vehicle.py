"""The ``mavlink`` vehicle against the simulated ArduCopter, over real loopback sockets.

The autopilot (:class:`alligatr.sim.autopilot.SimAutopilot`) runs in its own thread, faster
than real time; the run follows its clock. Whole missions take about 10 s of wall time.
"""

from __future__ import annotations

import dataclasses
import math
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from children import default_signals, stop
from integration.autopilots import Lockstep, Recording, wait_for

from alligatr.api import MotionContext, Setpoint
from alligatr.clock import ManualClock
from alligatr.engine.core import Decision
from alligatr.errors import VehicleError
from alligatr.geometry import FieldFrame
from alligatr.mission.model import Operator
from alligatr.mission.schema import resolve_params
from alligatr.motions import Lawnmower
from alligatr.report import format_summary
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.run.clocks import AutopilotClock
from alligatr.sim.autopilot import SimAutopilot
from alligatr.sim.link import LossyLink
from alligatr.validation import load
from alligatr.vehicles.mavlink import MavlinkVehicle

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")
SPEED = 30.0  # simulated seconds per wall second


@pytest.fixture
def autopilot() -> Iterator[Recording]:
    rec = Recording()
    rec.ap.start(speed=SPEED)
    yield rec
    rec.ap.stop()
    rec.ap.close()


def _run(url: str, **callbacks: Any) -> tuple[Run, RunResult]:
    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={"connect": url}),
              observers=[Callbacks(**callbacks)])
    return run, run.run()


def test_the_frames_convert_both_ways_about_the_ekf_origin() -> None:
    frame = FieldFrame((-9.144, -9.144))  # the reference mission's pad
    north, east, down = frame.to_ned(10.0, 20.0, 12.0)
    assert (north, east, down) == pytest.approx((29.144, 19.144, -12.0))
    assert frame.to_field(north, east, down) == pytest.approx((10.0, 20.0, 12.0))
    assert frame.yaw_to_field(0.0) == pytest.approx(math.pi / 2)  # nose north: +y
    assert frame.yaw_to_ned(0.0) == pytest.approx(math.pi / 2)  # along +x: east


def test_a_field_turned_from_north_turns_positions_velocities_and_yaws() -> None:
    # The field's y axis points east (bearing 90 deg), so its x axis points south.
    frame = FieldFrame((0.0, 0.0), math.radians(90.0))
    assert frame.to_ned(10.0, 0.0, 5.0) == pytest.approx((-10.0, 0.0, -5.0))
    assert frame.to_ned(0.0, 10.0, 0.0) == pytest.approx((0.0, 10.0, 0.0))
    assert frame.vector_to_field(1.0, 0.0) == pytest.approx((-1.0, 0.0))  # north: -x
    assert frame.yaw_to_field(math.pi / 2) == pytest.approx(math.pi / 2)  # east is +y
    assert frame.yaw_to_ned(0.0) == pytest.approx(math.pi)  # +x is south
    turned = FieldFrame((3.0, -4.0), math.radians(33.0))
    for x, y, z in ((1.0, 2.0, 3.0), (-50.0, 20.0, 0.0)):
        assert turned.to_field(*turned.to_ned(x, y, z)) == pytest.approx((x, y, z))
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert turned.yaw_to_field(turned.yaw_to_ned(yaw)) == pytest.approx(yaw)


def test_the_pad_is_surveyed_at_start_and_a_turned_field_flies_turned(
        autopilot: Recording) -> None:
    ap = autopilot.ap
    vehicle = _vehicle(autopilot.url)
    turned = dataclasses.replace(MISSION.field, heading_rad=math.radians(90.0))
    try:
        _start(vehicle, dataclasses.replace(MISSION, field=turned))
        assert any(e.startswith("the pad is ") for e in vehicle.events())
        state = vehicle.state()
        assert state is not None
        home = MISSION.field.home_m
        assert (state.x_m, state.y_m) == pytest.approx(home, abs=0.2)  # where it stands
        n0, e0, _ = _ned(ap)
        vehicle.command(Setpoint(home[0] + 8.0, home[1], 10.0))  # 8 m along the field's x
        _wait_for(lambda: abs(_ned(ap)[0] - (n0 - 8.0)) < 0.5, 5.0)  # ... is 8 m south
        assert abs(_ned(ap)[1] - e0) < 0.5
    finally:
        vehicle.close()


def test_a_whole_mission_flies_against_the_simulated_autopilot_over_tcp(
        autopilot: Recording) -> None:
    events: list[str] = []
    run, result = _run(autopilot.url, on_event=events.append)

    assert result.success, (result.reason, events)
    assert result.final_phase == "complete"
    assert isinstance(run.clock, AutopilotClock)  # a live run: on the autopilot's clock
    # It took off by itself (GUIDED, armed, NAV_TAKEOFF), then flew on position targets,
    # every one received in GUIDED.
    assert "mode STABILIZE -> GUIDED" in events
    assert len(autopilot.targets) > 400  # streamed for about five minutes
    assert {mode for _, mode in autopilot.targets} == {"GUIDED"}
    # The run's clock is the autopilot's: it began after the autopilot had booted.
    assert run.engine.changes[0].time_s > 1.0
    # The autopilot flew where the engine sent it: home, at the end.
    x, y, _ = FieldFrame(MISSION.field.home_m).to_field(*_ned(autopilot.ap))
    assert abs(x - MISSION.field.home_m[0]) < 1.5
    assert abs(y - MISSION.field.home_m[1]) < 1.5
    # ... where, with nobody to command it any more, it was left in LOITER for the pilot.
    assert "the run is over: left in LOITER" in events
    assert autopilot.ap.mode == "LOITER"


def _ned(ap: SimAutopilot) -> tuple[float, float, float]:
    x, y, z = ap.drone.position  # the autopilot's ENU frame about its EKF origin
    return y, x, -z


def test_a_pilot_takeover_stops_the_setpoints_until_guided_and_resumed(
        autopilot: Recording) -> None:
    ap = autopilot.ap
    marks: dict[str, float] = {}
    decisions: list[tuple[float, Decision]] = []
    events: list[str] = []

    def on_tick(decision: Decision, run: Run) -> None:
        now = decision.time_s
        decisions.append((now, decision))
        vehicle = run.vehicle
        assert isinstance(vehicle, MavlinkVehicle)
        if not noticed:
            take = vehicle._take_heartbeat

            def noting(msg: Any, now: float) -> None:  # when the vehicle hears of it
                take(msg, now)
                if vehicle._taken_over and "takeover" not in noticed:
                    noticed["takeover"] = ap.time_s
            vehicle._take_heartbeat = noting  # type: ignore[method-assign]
            noticed["wrapped"] = 0.0
        if "takeover" not in marks and run.engine.phase == "coarse":
            ap.operator_mode("LOITER")  # the pilot flips the switch during coarse
            marks["takeover"] = ap.time_s
        elif "guided" not in marks and "takeover" in marks and \
                ap.time_s > marks["takeover"] + 5.0:
            ap.operator_mode("GUIDED")  # ... and back, but has not resumed yet
            marks["guided"] = ap.time_s
        elif "resume" not in marks and "guided" in marks and ap.time_s > marks["guided"] + 3.0:
            assert isinstance(run.vehicle, MavlinkVehicle)
            assert run.vehicle.resume()
            marks["resume"] = ap.time_s
        elif "resume" in marks and ap.time_s > marks["resume"] + 5.0:
            marks["end_mode_is_guided"] = float(ap.mode == "GUIDED")
            raise KeyboardInterrupt  # enough: end the run as Ctrl-C does

    noticed: dict[str, float] = {}
    _, result = _run(autopilot.url, on_tick=on_tick, on_event=events.append)

    assert result.interrupted
    assert set(marks) == {"takeover", "guided", "resume", "end_mode_is_guided"}
    # It heard of the switch with the next heartbeat (5 Hz; a loaded machine may take longer
    # at 30x). No target reached the autopilot outside GUIDED once the vehicle knew (beyond
    # what was already on its way), nor after GUIDED came back until resumed.
    assert marks["takeover"] <= noticed["takeover"]
    late = [t for t, mode in autopilot.targets if mode != "GUIDED"
            and t > noticed["takeover"] + 0.5]
    assert late == []
    quiet = [t for t, _ in autopilot.targets if marks["guided"] < t < marks["resume"]]
    assert quiet == []
    assert any(t > marks["resume"] for t, _ in autopilot.targets)  # and then it flew on
    # The engine suspended itself meanwhile, and said why.
    held = [d for t, d in decisions if marks["takeover"] + 0.5 < t < marks["resume"]]
    assert held
    assert all(d.suspended and d.setpoint is None for d in held)
    assert any("the pilot has the vehicle (LOITER)" in e for e in events)
    assert "resumed in GUIDED" in events
    assert marks["end_mode_is_guided"]  # the pilot's GUIDED, flown on after the resume
    # Ctrl-C with the copter still ours: handed to LOITER, not left hovering in GUIDED.
    assert ap.mode == "LOITER"
    assert any(e.endswith(": left in LOITER") for e in events)


def _free_port(kind: socket.SocketKind = socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(("scheme", "says"), [
    ("udpin", "no heartbeat from an autopilot"),
    ("tcp", "cannot open"),
])
def test_run_against_a_port_where_nothing_answers_fails_in_time_with_one_line(
        scheme: str, says: str) -> None:
    # the port is found at the test's start, so that every collection names the same tests
    kind = socket.SOCK_DGRAM if scheme == "udpin" else socket.SOCK_STREAM
    url = f"{scheme}:127.0.0.1:{_free_port(kind)}"
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "alligatr.cli", "run", str(ROOT / "missions" / "alligatr.yaml"),
         "--vehicle", "mavlink", "--connect", url, "--timeout", "1"],
        capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - start

    assert done.returncode == 3, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("alligatr-fsm run: mavlink: ")
    assert says in lines[0]
    assert "Traceback" not in done.stderr + done.stdout
    assert elapsed < 15.0  # the 1 s timeout, pymavlink's connection retries, Python's start


def test_start_without_a_position_estimate_says_so_within_its_timeout() -> None:
    # The EKF never sets its origin: no LOCAL_POSITION_NED, so nothing may fly.
    ap = SimAutopilot("tcpin:127.0.0.1:0", ekf_ready_s=1e9)
    ap.start(speed=SPEED)
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema, {
        "connect": f"tcp:127.0.0.1:{ap.port}", "ready_timeout": "1 s"}))
    try:
        with pytest.raises(VehicleError, match="no position estimate within 1 s"):
            vehicle.start(MISSION)
        assert not ap.armed
    finally:
        vehicle.close()
        ap.stop()
        ap.close()


def _wait_for(condition: Any, timeout_s: float = 10.0) -> None:
    wait_for(condition, timeout_s)


def _start(vehicle: MavlinkVehicle, mission: Any = MISSION) -> None:
    """Connect, launch, and wait until the take-off is done (setpoints go out from then)."""
    vehicle.start(mission)
    _wait_for(lambda: not vehicle.taking_off)


def test_the_vehicle_itself_sends_nothing_while_the_pilot_has_it(autopilot: Recording) -> None:
    # Below the engine (which suspends itself too): a command() during a takeover is dropped
    # by the vehicle, also once the mode is GUIDED again, until resume().
    ap = autopilot.ap
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                            {"connect": autopilot.url}))
    try:
        _start(vehicle)
        assert ap.drone.position[2] > 5.0
        home_x, home_y = MISSION.field.home_m
        target = Setpoint(home_x + 3.0, home_y + 3.0, 10.0)
        vehicle.command(target)  # streamed at 10 Hz from now on
        _wait_for(lambda: len(autopilot.targets) >= 1)
        ap.operator_mode("LOITER")
        _wait_for(lambda: any("pilot has the vehicle" in e for e in vehicle.events()))
        time.sleep(0.05)  # a copy already on its way when the vehicle heard of it lands
        known = len(autopilot.targets)  # from here on the vehicle knows: nothing more
        assert vehicle.state() is not None
        assert not vehicle.state().guided
        vehicle.command(target)
        ap.operator_mode("GUIDED")
        _wait_for(lambda: vehicle.state().mode == "GUIDED")  # type: ignore[union-attr]
        vehicle.command(target)
        time.sleep(0.3)
        assert len(autopilot.targets) == known
        assert any("setpoint not sent: the copter is in LOITER, not GUIDED" in e
                   for e in vehicle.events())
        assert vehicle.resume()
        vehicle.command(target)
        _wait_for(lambda: len(autopilot.targets) > known)
        assert autopilot.targets[-1][1] == "GUIDED"
    finally:
        vehicle.close()


def test_a_mission_flies_from_the_command_line_against_the_autopilot_command() -> None:
    # Two processes, as a user runs them: `alligatr-fsm autopilot` in one terminal, `run
    # --vehicle mavlink` in the other, over TCP on loopback.
    port = _free_port()
    with subprocess.Popen(
            [sys.executable, "-m", "alligatr.cli", "autopilot", "--listen",
             f"tcpin:127.0.0.1:{port}", "--speed", str(SPEED), "--ekf-ready", "1"],
            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
            preexec_fn=default_signals) as server:
        try:
            assert server.stdout is not None
            banner = server.stdout.readline()
            assert f"simulated ArduCopter on tcpin:127.0.0.1:{port}" in banner
            done = subprocess.run(
                [sys.executable, "-m", "alligatr.cli", "run",
                 str(ROOT / "missions" / "alligatr.yaml"), "--vehicle", "mavlink", "--connect",
                 f"tcp:127.0.0.1:{port}"], capture_output=True, text=True, timeout=120)
        finally:
            stop(server)  # Ctrl-C (then SIGTERM, SIGKILL: never a wait for ever)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    assert "on the mavlink vehicle" in done.stdout
    assert "SUCCESS: complete in" in done.stdout
    assert "vehicle: mode STABILIZE -> GUIDED" in done.stdout
    assert server.returncode == 0


def test_a_closed_stdout_does_not_end_a_flight_on_the_autopilot(autopilot: Recording) -> None:
    # A killed `tee` or log pipe: the flight goes on to its end, its output dropped.
    with subprocess.Popen(
            [sys.executable, "-m", "alligatr.cli", "run", str(ROOT / "missions" / "alligatr.yaml"),
             "--vehicle", "mavlink", "--connect", autopilot.url], stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        assert proc.stdout is not None
        assert proc.stderr is not None
        proc.stdout.readline()
        proc.stdout.close()
        err = proc.stderr.read()
        proc.wait(timeout=120)
    assert proc.returncode == 0, err  # the mission completed: its own status
    assert "stdout failed (BrokenPipeError" in err
    assert autopilot.ap.mode == "LOITER"  # left there at the run's end, as always
    assert len(autopilot.targets) > 100  # it flew the mission, not a second of it


@pytest.mark.parametrize(("args", "says"), [
    (["--speed", "fast"], "--speed 'fast': expected a number from 0.001 to 1000000, or max"),
    (["--ekf-ready", "-1"], "--ekf-ready -1.0: expected seconds"),
    (["--imu-settle", "nan"], "--imu-settle nan: expected seconds"),
    (["--param", "FS_GCS_ENABL=1"], "no parameter FS_GCS_ENABL: did you mean FS_GCS_ENABLE?"),
    (["--param", "DISARM_DELAY=soon"], "DISARM_DELAY's value must be a finite number"),
    (["--param", "DISARM_DELAY"], "--param 'DISARM_DELAY': expected NAME=VALUE"),
    (["--listen", "tcpin:127.0.0.1:99999"], "cannot open tcpin:127.0.0.1:99999"),
    (["--listen", "tcpin:127.0.0.1:0", "--gcs", "udpout:127.0.0.1:99999"],
     "cannot open tcpin:127.0.0.1:0 and udpout:127.0.0.1:99999"),
])
def test_the_autopilot_command_refuses_bad_arguments_in_one_line(args: list[str],
                                                                 says: str) -> None:
    done = subprocess.run([sys.executable, "-m", "alligatr.cli", "autopilot", *args],
                          capture_output=True, text=True, timeout=30)
    assert done.returncode in (2, 3), done
    assert says in done.stderr
    assert "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


# --- a bad link: the autopilot on UDP behind alligatr.sim.link.LossyLink ----------------------

SET_POSITION_TARGET_LOCAL_NED, COMMAND_ACK = 84, 77


@pytest.fixture
def lossy() -> Iterator[tuple[SimAutopilot, LossyLink]]:
    ap = SimAutopilot("udpin:127.0.0.1:0", ekf_ready_s=1.0, params={"DISARM_DELAY": 0.0})
    link = LossyLink(("127.0.0.1", ap.port), seed=3)
    yield ap, link
    link.close()
    ap.stop()
    ap.close()


def test_a_mission_completes_through_a_link_that_loses_repeats_reorders_and_corrupts(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    for faults in (link.up, link.down):
        faults.drop, faults.duplicate, faults.reorder, faults.corrupt = 0.02, 0.05, 0.05, 0.02
    ap.start(speed=SPEED)

    _, result = _run(f"udpout:127.0.0.1:{link.port}")

    assert result.success, result.reason
    for direction in ("up", "down"):
        for what in ("dropped", "duplicated", "reordered", "corrupted"):
            assert link.counts[(direction, what)] > 0, (direction, what)


def test_lost_acknowledgements_are_retried_then_reported(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=SPEED)
    params = {"connect": f"udpout:127.0.0.1:{link.port}", "command_timeout": "0.3 s"}
    # Half of them lost: the retries get every command through, and the copter flies (with
    # 10 retries a command fails once in 2,000 runs).
    link.down.drop, link.down.only = 0.5, {COMMAND_ACK}
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                            {**params, "retries": 10}))
    try:
        vehicle.start(MISSION)
        assert ap.armed
        assert ap.mode == "GUIDED"
        assert link.counts[("down", "dropped")] > 0
    finally:
        vehicle.close()
    # All of them lost: three tries, then a clear error, in about a second.
    link.down.drop = 1.0
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema, params))
    start = time.monotonic()
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "no acknowledgement from the autopilot after 3 tries of 0.3 s")):
            vehicle.start(MISSION)
    finally:
        vehicle.close()
    assert time.monotonic() - start < 5.0


def test_the_link_dropped_mid_trail_stops_the_setpoints_until_it_is_back(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=10.0)
    marks: dict[str, float] = {}
    decisions: list[tuple[float, Decision]] = []
    events: list[str] = []

    def on_tick(decision: Decision, run: Run) -> None:
        wall = time.monotonic()
        decisions.append((wall, decision))
        if "dropped" not in marks and run.engine.phase == "trail":
            link.silence(5.0)  # the radio dies for 5 s of wall time, 50 s of the autopilot's
            marks["dropped"] = wall
        elif "dropped" in marks and wall > marks["dropped"] + 8.0:
            raise KeyboardInterrupt

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": f"udpout:127.0.0.1:{link.port}", "link_timeout": "1 s"}),
        observers=[Callbacks(on_tick=on_tick, on_event=events.append)])
    result = run.run()

    assert result.interrupted
    assert any(e.startswith("link lost") for e in events), events
    assert any(e.startswith("link back after") for e in events), events
    # What the vehicle tried to send into the dead link: the stream of the moment before the
    # estimate went stale (1 s at 10 Hz), then nothing for the other four seconds.
    assert link.silenced[("up", SET_POSITION_TARGET_LOCAL_NED)] <= 13
    # The engine held off while the telemetry was stale, and flew on once it was back.
    dropped = marks["dropped"]
    assert all(d.suspended for t, d in decisions if dropped + 1.5 < t < dropped + 5.0)
    assert any(not d.suspended and d.setpoint is not None
               for t, d in decisions if t > dropped + 6.0)


@pytest.mark.parametrize("ending", [KeyboardInterrupt, RuntimeError])
def test_a_run_that_ends_badly_leaves_the_copter_in_its_on_crash_mode(
        autopilot: Recording, ending: type[BaseException]) -> None:
    # Ctrl-C or an error in the middle of search: the copter is not left hovering in GUIDED
    # (ArduCopter never times a GUIDED target out) but handed to LOITER.
    events: list[str] = []

    def on_tick(decision: Decision, run: Run) -> None:
        if run.engine.phase == "search":
            raise ending("stop")

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink",
                                  vehicle_params={"connect": autopilot.url}),
              observers=[Callbacks(on_tick=on_tick, on_event=events.append)])
    if ending is KeyboardInterrupt:
        assert run.run().interrupted
    else:
        with pytest.raises(RuntimeError):
            run.run()
    _wait_for(lambda: autopilot.ap.mode == "LOITER")
    assert any(e.endswith(": left in LOITER") for e in events), events


def _mode(run: Run) -> str | None:
    state = run.vehicle.state()
    return state.mode if state is not None else None


def test_a_motion_stalled_past_the_watchdog_is_the_named_cause_of_the_suspended_end(
        autopilot: Recording, monkeypatch: pytest.MonkeyPatch) -> None:
    # Search's first step stalls the planner until the watchdog has handed the copter to
    # LOITER (2 s of wall time without a setpoint), and on the run's plugin clock it took
    # 10 s: an overrun is certain however loaded the machine. The mission then stays
    # suspended (the copter is the pilot's) to the run's limit, 90 s after its own 20 s.
    ap = autopilot.ap
    clock = ManualClock()
    plain = Lawnmower.step
    stalled: list[str] = []

    def step(self: Lawnmower, ctx: MotionContext) -> Setpoint:
        if not stalled:
            # until the vehicle has the autopilot's word for it (its heartbeat in LOITER),
            # not only the autopilot: on a loaded machine the heartbeat comes later
            _wait_for(lambda: ap.mode == "LOITER" and _mode(run) == "LOITER", 20.0)
            stalled.append(ap.mode)
            clock.advance(10.0)
        return plain(self, ctx)

    monkeypatch.setattr(Lawnmower, "step", step)
    faults: list[str] = []
    events: list[str] = []
    decisions: list[Decision] = []
    short = dataclasses.replace(MISSION, mission_time_s=20.0)
    run = Run(short, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": autopilot.url}), observers=[Callbacks(
            on_fault=faults.append, on_event=events.append,
            on_tick=lambda decision, _: decisions.append(decision))], plugin_clock=clock.now)
    result = run.run()

    assert stalled == ["LOITER"]
    assert "no setpoint from the planner for 2.0 s: left in LOITER" in [
        re.sub(r"for \d+\.\d s", "for 2.0 s", e) for e in events], events
    assert faults == [
        "lawnmower.step: took 10.0 s, over its 0.5 s budget",
        "lawnmower.step: the planner waited 10.0 s for it, and the copter left GUIDED for "
        "LOITER meanwhile: switch it back to GUIDED and resume to give it back to the mission"]
    # Suspended from the stall to the end: the pilot's, by design, until GUIDED and resume.
    after = decisions[[d.phase for d in decisions].index("search") + 1:]
    assert after
    assert all(d.suspended.startswith("the vehicle is in LOITER") for d in after)
    assert result.final_phase == "search"
    assert re.fullmatch(
        r"out of time in search: the run's limit passed \(the mission's 20 s and 90 s to fly "
        r"home\); the motion 'lawnmower' overran its 0\.5 s budget by 9\.5 s \(step took "
        r"10\.0 s\); then the watchdog left the copter in LOITER \(no setpoint from the "
        r"planner for \d+\.\d s\)", result.reason), result.reason
    assert result.faults == {"lawnmower": 1}
    assert format_summary(result, run).splitlines()[-1] == (
        "faults: lawnmower x1 (step ran 10.0 s, over the 0.5 s budget)")


def test_on_a_crash_a_pilot_who_has_taken_over_keeps_their_mode(autopilot: Recording) -> None:
    ap = autopilot.ap
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                            {"connect": autopilot.url}))
    try:
        vehicle.start(dataclasses.replace(MISSION, operator=Operator(on_crash="RTL")))
        ap.operator_mode("ALT_HOLD")
        _wait_for(lambda: vehicle.state().mode == "ALT_HOLD")  # type: ignore[union-attr]
        assert not vehicle.emergency("the run failed")
        time.sleep(0.3)
        assert ap.mode == "ALT_HOLD"
    finally:
        vehicle.close()


# --- refusals, late and stale messages, the planner's watchdog, signals ----------------------

HEARTBEAT = 0


def _vehicle(url: str, **params: Any) -> MavlinkVehicle:
    return MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                         {"connect": url, **params}))


def test_a_refused_take_off_says_why_and_disarms_the_copter() -> None:
    rec = Recording(params={"DISARM_DELAY": 0})  # no auto-disarm: only the vehicle disarms
    ap = rec.ap

    def refuse(altitude_m: float, *, pilot_may_navigate: bool) -> int:
        ap.copter.texts.append((2, "Takeoff: throttle check failed"))  # after the ack
        return 4  # MAV_RESULT_FAILED
    ap._command_takeoff = refuse  # type: ignore[method-assign]
    ap.start(speed=SPEED)
    vehicle = _vehicle(rec.url)
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "take-off to 9.1 m refused by the autopilot: FAILED (Takeoff: throttle check "
                "failed); disarmed again")):
            vehicle.start(MISSION)
        assert not ap.armed
        assert rec.targets == []
    finally:
        vehicle.close()
        ap.stop()
        ap.close()


def test_late_acknowledgements_are_taken_even_when_a_retry_is_under_way(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=2.0)  # at 30x, 1.2 s late would be 36 s: past ArduCopter's auto-disarm
    link.down.only = {COMMAND_ACK}
    for delay in (0.5, 1.2):  # within the 1 s timeout; after it, during the retry
        link.down.delay = delay
        vehicle = _vehicle(f"udpout:127.0.0.1:{link.port}", command_timeout="1 s")
        try:
            vehicle.start(MISSION)
            assert ap.armed
            assert ap.mode == "GUIDED"
            _wait_for(lambda: ap.drone.position[2] > 1.0)
        finally:
            vehicle.close()
        assert link.counts[("down", "delayed")] > 0


def test_a_stale_heartbeat_delivered_late_is_not_a_takeover(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=SPEED)
    vehicle = _vehicle(f"udpout:127.0.0.1:{link.port}")
    try:
        vehicle.start(MISSION)
        ap.operator_mode("LOITER")
        _wait_for(lambda: vehicle.state().mode == "LOITER")  # type: ignore[union-attr]
        time.sleep(0.3)
        old = link.last("down", HEARTBEAT)  # a heartbeat that says LOITER
        assert old is not None
        ap.operator_mode("GUIDED")
        _wait_for(lambda: vehicle.state().mode == "GUIDED")  # type: ignore[union-attr]
        assert vehicle.resume()
        link.inject("down", old)  # the radio's late copy of it
        time.sleep(0.5)
        state = vehicle.state()
        assert state is not None
        assert state.mode == "GUIDED"
        assert state.guided
        assert not [e for e in vehicle.events() if "the pilot has the vehicle" in e
                    and "resumed" not in e][1:]  # the one real takeover only
    finally:
        vehicle.close()


def _lockstep(rec: Recording, **params: Any) -> Lockstep:
    """A vehicle on ``rec`` whose clock moves only with the autopilot's steps."""
    clock = ManualClock()
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                            {"connect": rec.url, **params}), clock=clock)
    return Lockstep(rec, vehicle, clock)


@pytest.fixture
def stepped() -> Iterator[Recording]:
    rec = Recording()
    yield rec
    rec.ap.close()


def test_setpoints_stream_steadily_and_a_silent_planner_leaves_the_copter_in_loiter(
        stepped: Recording) -> None:
    # Time is the test's: the autopilot is stepped here and the vehicle's clock with it.
    run = _lockstep(stepped, setpoint_rate="20 Hz", planner_timeout="1 s")
    vehicle, ap = run.vehicle, stepped.ap
    quick = dataclasses.replace(MISSION, planner=dataclasses.replace(MISSION.planner,
                                                                     rate_hz=4.0))
    try:
        run.call(lambda: vehicle.start(quick), 20.0)  # at 4 Hz, three ticks are 0.75 s
        run.until(lambda: not vehicle.taking_off, 20.0)
        state = vehicle.state()
        assert state is not None
        before = len(stepped.targets)
        vehicle.command(Setpoint(state.x_m, state.y_m, 10.0))
        run.step(0.7)  # one command, streamed at 20 Hz until the next
        streamed = len(stepped.targets) - before
        assert 14 <= streamed <= 15, streamed  # the command and 0.7 s at 20 Hz
        assert ap.mode == "GUIDED"
        waited = run.until(lambda: ap.mode == "LOITER", 2.0)  # no new setpoint for a second
        assert 0.25 <= waited <= 0.5, waited
        assert vehicle.planner_timeout_s == 1.0
        events: list[str] = []

        def told() -> bool:
            events.extend(vehicle.events())
            return any(e.startswith("no setpoint from the planner for 1.") and
                       e.endswith(": left in LOITER") for e in events)
        run.until(told, 1.0)  # once a heartbeat shows LOITER
        count = len(stepped.targets)
        run.step(1.0)
        assert len(stepped.targets) == count  # and nothing more goes out
    finally:
        vehicle.close()
    # A slower planner gets a longer watchdog: three of its ticks.
    slow = _lockstep(stepped, planner_timeout="1 s")
    try:
        slow.call(lambda: slow.vehicle.connect(dataclasses.replace(
            MISSION, planner=dataclasses.replace(MISSION.planner, rate_hz=0.5))), 20.0)
        assert slow.vehicle.planner_timeout_s == 6.0
    finally:
        slow.vehicle.close()


def test_parameters_that_contradict_the_mission_refuse_the_arming() -> None:
    rec = Recording(params={"FS_GCS_ENABLE": 0, "FENCE_RADIUS": 50})
    rec.ap.start(speed=SPEED)
    try:
        vehicle = _vehicle(rec.url)
        try:
            with pytest.raises(VehicleError) as raised:
                vehicle.start(MISSION)
        finally:
            vehicle.close()
        text = str(raised.value)
        assert text.startswith("not arming: the autopilot's parameters contradict the mission")
        assert "FS_GCS_ENABLE is 0" in text
        assert "FENCE_RADIUS" in text
        assert not rec.ap.armed
        # only warned: it flies, and says what is wrong
        vehicle = _vehicle(rec.url, preflight="warn")
        try:
            vehicle.start(MISSION)
            assert rec.ap.armed
            events = vehicle.events()
            assert any(e.startswith("preflight: FS_GCS_ENABLE is 0") for e in events), events
        finally:
            vehicle.close()
    finally:
        rec.ap.stop()
        rec.ap.close()


def test_sigterm_to_a_run_on_the_autopilot_leaves_the_copter_in_loiter(
        autopilot: Recording) -> None:
    with subprocess.Popen(
            [sys.executable, "-m", "alligatr.cli", "run", str(ROOT / "missions" / "alligatr.yaml"),
             "--vehicle", "mavlink", "--connect", autopilot.url], stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=default_signals) as proc:
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                if "takeoff -> search" in line:
                    break
            proc.send_signal(signal.SIGTERM)
            out, err = proc.communicate(timeout=30)
        finally:
            stop(proc, signal.SIGTERM)
    assert proc.returncode == 130, out + err
    assert "vehicle: interrupted: left in LOITER" in out
    assert "FAILED: interrupted in" in out
    assert autopilot.ap.mode == "LOITER"
    assert "Traceback" not in err


def test_the_state_says_where_on_earth_and_how_old_each_source_is(
        autopilot: Recording) -> None:
    vehicle = _vehicle(autopilot.url)
    try:
        vehicle.start(MISSION)
        time.sleep(0.6)  # GLOBAL_POSITION_INT comes at 2 Hz
        state = vehicle.state()
        assert state is not None
        assert state.latitude_deg == pytest.approx(40.0, abs=1e-3)  # the autopilot's pad
        assert state.longitude_deg == pytest.approx(-105.0, abs=1e-3)
        assert set(state.ages_s) >= {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE",
                                     "GLOBAL_POSITION_INT", "SYS_STATUS"}
        assert max(state.ages_s.values()) < 1.0
        autopilot.ap.stop()  # the autopilot falls silent
        time.sleep(0.5)
        stale = vehicle.state()
        assert stale is not None
        assert min(stale.ages_s.values()) >= 0.45
    finally:
        vehicle.close()


def test_a_serial_link_named_device_colon_baud_flies(autopilot: Recording) -> None:
    # A pseudo-terminal stands in for the Cube's TELEM2 wire: its far end is relayed to the
    # autopilot's TCP port; the vehicle opens the device as a serial port, at 57600 baud.
    import os
    import pty
    import select as select_

    master, slave = pty.openpty()
    tty_name = os.ttyname(slave)
    stop = False
    link = socket.create_connection(("127.0.0.1", autopilot.ap.port))

    def relay() -> None:
        while not stop:
            ready, _, _ = select_.select([master, link], [], [], 0.05)
            if master in ready:
                link.sendall(os.read(master, 4096))
            if link in ready:
                data = link.recv(4096)
                if not data:
                    return
                os.write(master, data)
    import threading
    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    vehicle = _vehicle(f"{tty_name}:57600")
    try:
        vehicle.start(MISSION)
        assert autopilot.ap.armed
        state = vehicle.state()
        assert state is not None
        assert state.mode == "GUIDED"
    finally:
        vehicle.close()
        stop = True
        thread.join(timeout=2.0)
        link.close()
        os.close(master)
        os.close(slave)


def test_serial_urls_split_into_device_and_baud() -> None:
    from alligatr.vehicles.mavlink import serial_device

    assert serial_device("/dev/ttyTHS1:57600", 115200) == ("/dev/ttyTHS1", 57600)
    assert serial_device("/dev/ttyACM0", 115200) == ("/dev/ttyACM0", 115200)
    assert serial_device("COM3:921600", 57600) == ("COM3", 921600)
    assert serial_device("tcp:127.0.0.1:5760", 57600) == ("tcp:127.0.0.1:5760", 57600)
    assert serial_device("udpin:0.0.0.0:14550", 57600) == ("udpin:0.0.0.0:14550", 57600)


def _heartbeat_of(component: int, *, autopilot: int, kind: int) -> bytes:
    """A MAVLink 2 HEARTBEAT from ``component`` of system 1, disarmed, custom mode 0."""
    from alligatr.sim.autopilot.routing import mavlink2

    encoder = mavlink2.MAVLink(None, srcSystem=1, srcComponent=component)
    return bytes(encoder.heartbeat_encode(kind, autopilot, 0, 0, 3).pack(encoder))


def test_a_cameras_heartbeat_is_not_the_autopilots(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=SPEED)
    vehicle = _vehicle(f"udpout:127.0.0.1:{link.port}")
    camera = _heartbeat_of(100, autopilot=8, kind=30)  # MAV_AUTOPILOT_INVALID, MAV_TYPE_CAMERA
    try:
        vehicle.start(MISSION)
        vehicle.events()  # the launch's
        for _ in range(5):
            link.inject("down", camera)  # a camera on the same system: disarmed, mode 0
            time.sleep(0.1)
        state = vehicle.state()
        assert state is not None
        assert state.armed
        assert state.guided
        assert state.mode == "GUIDED"
        assert not [e for e in vehicle.events() if "pilot" in e or "STABILIZE" in e]
    finally:
        vehicle.close()


def test_ctrl_c_between_guided_and_the_end_of_the_take_off_leaves_loiter(
        autopilot: Recording) -> None:
    vehicle = _vehicle(autopilot.url)
    try:
        vehicle.connect(MISSION)
        vehicle._set_mode("GUIDED")  # the launch, stopped half way: GUIDED and armed
        vehicle._arm()
        _wait_for(lambda: vehicle.state().armed)  # type: ignore[union-attr]
        assert vehicle.emergency("interrupted")
        _wait_for(lambda: autopilot.ap.mode == "LOITER")
    finally:
        vehicle.close()


def test_the_watchdog_keeps_out_of_an_abort_whose_commands_are_lost_for_a_while(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=SPEED)
    vehicle = _vehicle(f"udpout:127.0.0.1:{link.port}")
    try:
        vehicle.start(MISSION)
        state = vehicle.state()
        assert state is not None
        vehicle.command(Setpoint(state.x_m, state.y_m, 10.0))
        link.up.drop, link.up.only = 1.0, {76}  # every COMMAND_LONG lost ...
        threading.Timer(2.3, lambda: setattr(link.up, "drop", 0.0)).start()  # ... for 2.3 s
        assert vehicle.abort() == ""  # the third try gets through
        _wait_for(lambda: ap.mode == "RTL")
        time.sleep(0.5)
        events = vehicle.events()
        assert "abort: left in RTL" in events, events
        assert not [e for e in events if "LOITER" in e]
        assert ap.mode == "RTL"
    finally:
        vehicle.close()


def test_an_autopilot_that_goes_away_is_a_lost_link_quietly_not_a_stall(
        capfd: pytest.CaptureFixture[str]) -> None:
    rec = Recording()
    ap = rec.ap
    ap.start(speed=5.0)
    marks: dict[str, float] = {}
    gaps: list[float] = []
    events: list[str] = []

    def on_tick(decision: Decision, run: Run) -> None:
        wall = time.monotonic()
        if "gone" not in marks and run.engine.phase == "search":
            ap.stop()
            ap.close()  # connection refused from now on
            marks["gone"] = wall
        elif "gone" in marks:
            gaps.append(wall - marks.get("last", wall))
            if wall > marks["gone"] + 6.0:
                raise KeyboardInterrupt
        marks["last"] = wall

    run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": rec.url}), observers=[Callbacks(on_tick=on_tick, on_event=events.append)])
    result = run.run()
    assert result.interrupted
    assert any(e.startswith("link lost") for e in events), events
    assert max(gaps) < 1.0  # the loop was never held up by the dead link
    # The time in the last phase without a link is told apart from the time the mission
    # flew it (the link went in search, which may have handed over to boundary by then).
    last, entered, left = result.phases[-1]
    dead = result.suspended[last]["no telemetry"]
    assert 3.0 < dead <= left - entered, (dead, result.phases)
    assert f"{last} {left - entered:.1f} s (of it {dead:.1f} s with no telemetry)" in \
        format_summary(result, run)
    out, _ = capfd.readouterr()
    assert "reconnect" not in out
    assert "EOF on TCP" not in out


def test_heartbeat_age_by_sequence_number_holds_at_any_message_rate() -> None:
    # A 1 Hz heartbeat among 50 to 250 messages a second (the counter wraps within the
    # second at the highest rates): every heartbeat counts, and a late copy of an old one
    # does not. The clock is left real; the messages come far faster than the 0.5 s bound.
    for per_heartbeat in (50, 150, 250):
        vehicle = _vehicle("udpin:127.0.0.1:0")
        seq = 0
        kept = []
        for _beat in range(6):
            for _ in range(per_heartbeat - 1):
                seq = (seq + 1) % 256
                vehicle._note_seq(seq)
            seq = (seq + 1) % 256
            kept.append(not vehicle._overtaken(seq))
            vehicle._note_seq(seq)
        assert all(kept), per_heartbeat
        old = (seq - 40) % 256  # a heartbeat's number from a moment ago, delivered now
        assert vehicle._overtaken(old)
        assert not vehicle._overtaken((seq + 1) % 256)  # and the next real one still counts


def test_a_failed_abort_does_not_set_off_the_watchdog(
        lossy: tuple[SimAutopilot, LossyLink]) -> None:
    ap, link = lossy
    ap.start(speed=SPEED)
    vehicle = _vehicle(f"udpout:127.0.0.1:{link.port}", command_timeout="0.8 s")
    try:
        vehicle.start(MISSION)
        state = vehicle.state()
        assert state is not None
        vehicle.command(Setpoint(state.x_m, state.y_m, 10.0))
        link.up.drop, link.up.only = 1.0, {76}  # every COMMAND_LONG lost, for good
        assert "no acknowledgement" in vehicle.abort()  # 2.4 s, longer than the watchdog's
        link.up.drop = 0.0  # the link is back: a mode command now would go through
        time.sleep(0.3)  # the run takes a moment before its next setpoint
        vehicle.command(Setpoint(state.x_m, state.y_m, 10.0))
        assert not [e for e in vehicle.events() if "no setpoint from the planner" in e]
        assert ap.mode == "GUIDED"
    finally:
        vehicle.close()
