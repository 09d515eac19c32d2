"""The MAVLink vehicle's launch as ArduCopter needs it, and how a live run says why it ended.

Against the simulated ArduCopter (which follows ArduCopter's source, ``docs/arducopter.md``)
over loopback TCP. Most tests are in lockstep (:class:`integration.autopilots.Lockstep`): the
autopilot is stepped here and the vehicle's clock moves with it, so every timeout is the
test's time. The whole runs follow the autopilot's clock at a multiple of real time.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from integration.autopilots import Lockstep, Recording

from alligatr.api import Setpoint
from alligatr.clock import ManualClock
from alligatr.engine.core import Decision
from alligatr.errors import VehicleError
from alligatr.mission.schema import resolve_params
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.sim import arducopter
from alligatr.validation import load
from alligatr.vehicles.mavlink import MavlinkVehicle

ROOT = Path(__file__).resolve().parents[2]
MAV_CMD_SET_MESSAGE_INTERVAL, MSG_ATTITUDE = 511, 30
MISSION = load(ROOT / "missions" / "alligatr.yaml")
ARM, RUN_PREARM_CHECKS = 400, 401  # MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_RUN_PREARM_CHECKS
TAKEOFF_M = MISSION.field.altitude_min_m


@pytest.fixture
def rec() -> Iterator[Recording]:
    recording = Recording(params={"DISARM_DELAY": 10.0})  # ArduCopter's own: lockstep is exact
    yield recording
    recording.ap.close()


def _lockstep(rec: Recording, **params: Any) -> Lockstep:
    clock = ManualClock()
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema,
                                            {"connect": rec.url, **params}), clock=clock)
    return Lockstep(rec, vehicle, clock)


def _failing_in_thread(call: Any) -> tuple[threading.Thread, dict[str, BaseException]]:
    """Run ``call`` in a started thread; the VehicleError it raises lands in the dict."""
    box: dict[str, BaseException] = {}

    def run() -> None:
        try:
            call()
        except VehicleError as exc:
            box["error"] = exc
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, box


def _events(vehicle: MavlinkVehicle, seen: list[str]) -> list[str]:
    seen.extend(vehicle.events())
    return seen


def _no_climb(rec: Recording) -> None:
    """The autopilot accepts NAV_TAKEOFF but the copter does not climb (ArduCopter does so in
    LOITER with the pilot's throttle stick down)."""
    copter = rec.ap.copter

    def takeoff(altitude_m: float, pilot_may_navigate: bool = False) -> int:
        return arducopter.ACCEPTED if copter.armed and copter.land_complete else arducopter.FAILED
    copter.takeoff = takeoff  # type: ignore[method-assign]


def test_no_setpoint_reaches_the_autopilot_before_the_take_off_is_in_the_air(
        rec: Recording) -> None:
    run = _lockstep(rec)
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        assert vehicle.taking_off
        home = MISSION.field.home_m
        climbing = 0.0
        while vehicle.taking_off:  # the planner's setpoints, held while the take-off climbs
            vehicle.command(Setpoint(home[0], home[1], 12.0))
            run.step(0.1)
            climbing += 0.1
            assert climbing < 20.0, "the take-off never finished"
        assert rec.targets == []  # not one reached the autopilot while it climbed
        assert rec.ap.copter.landed_state == arducopter.IN_AIR
        assert abs(rec.ap.drone.position[2] - TAKEOFF_M) < 0.05
        vehicle.command(Setpoint(home[0], home[1], 12.0))
        run.until(lambda: abs(rec.ap.drone.position[2] - 12.0) < 0.05, 10.0)
        assert set(rec.landed) == {arducopter.IN_AIR}  # every target came in the air
        assert rec.ap.armed  # ArduCopter's 10 s auto-disarm never had a landed copter
        events = vehicle.events()
        assert (f"taking off to {TAKEOFF_M:.1f} m: no setpoint until it is in the air there"
                in events)
        assert any(e.startswith("setpoint not sent: the take-off is climbing (0.0 m of 9.1 m, "
                                "the autopilot says on the ground") for e in events), events
        assert any(e.startswith("take-off done: in the air at 9.") for e in events), events
    finally:
        vehicle.close()


def test_streams_asked_for_while_the_autopilot_starts_up_are_asked_for_again() -> None:
    # ArduCopter forgets the intervals asked for while it starts up (its heartbeat's BOOT):
    # the vehicle asks again for a stream that sends nothing, and flies.
    rec = Recording(start_up_s=2.5, ekf_ready_s=4.0)
    run = _lockstep(rec)
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 40.0)
        asked = [t for t, p1 in rec.commanded(MAV_CMD_SET_MESSAGE_INTERVAL)
                 if p1 == MSG_ATTITUDE]
        assert asked[0] < 2.5 < asked[-1], asked  # once while it booted, again after
        assert vehicle.state() is not None
        run.until(lambda: not vehicle.taking_off, 20.0)
    finally:
        vehicle.close()
        rec.ap.close()


def test_arming_waits_for_the_prearm_checks_and_says_what_it_waits_for() -> None:
    rec = Recording(imu_settle_s=6.0)  # the gyros settle 6 s after boot
    run = _lockstep(rec)
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        arms = rec.commanded(ARM)
        assert len(arms) == 1  # never refused: it asked only once the checks passed
        assert arms[0][0] >= 6.0
        assert rec.commanded(RUN_PREARM_CHECKS)  # asked for the reasons while it waited
        events = vehicle.events()
        assert any(e.startswith("waiting for the autopilot to be ready to arm: its pre-arm "
                                "checks fail (PreArm: ") and "inconsistent" in e
                   for e in events), events
    finally:
        vehicle.close()
        rec.ap.close()


def test_an_autopilot_not_ready_to_arm_in_time_is_refused_with_its_reasons() -> None:
    rec = Recording(imu_settle_s=1000.0)
    run = _lockstep(rec, arm_timeout="3 s")
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "the autopilot was not ready to arm within 3 s: its pre-arm checks fail "
                "(PreArm: Accels inconsistent)")):
            run.call(lambda: run.vehicle.start(MISSION), 30.0)
        assert rec.commanded(ARM) == []
        assert not rec.ap.armed
    finally:
        run.vehicle.close()
        rec.ap.close()


def _refusing(rec: Recording, reasons: list[str], times: int) -> None:
    """The autopilot refuses the first ``times`` armings with ``reasons`` (after the ack)."""
    copter = rec.ap.copter
    arm = copter.arm
    left = [times]

    def refuse(force: bool = False) -> int:
        if left[0] > 0:
            left[0] -= 1
            copter.texts.extend((arducopter.CRITICAL, r) for r in reasons)
            return arducopter.FAILED
        return arm(force)
    copter.arm = refuse  # type: ignore[method-assign]


def test_a_passing_arming_refusal_is_tried_again(rec: Recording) -> None:
    _refusing(rec, ["Arm: Gyros inconsistent"], times=2)
    run = _lockstep(rec)
    try:
        run.call(lambda: run.vehicle.start(MISSION), 30.0)
        assert len(rec.commanded(ARM)) == 3
        assert rec.ap.armed
        assert "arming refused (Arm: Gyros inconsistent): trying again" in run.vehicle.events()
    finally:
        run.vehicle.close()


def test_a_final_arming_refusal_says_why_at_once(rec: Recording) -> None:
    _refusing(rec, ["Arm: Safety Switch"], times=1)
    run = _lockstep(rec)
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "arming refused by the autopilot: FAILED (Arm: Safety Switch)")):
            run.call(lambda: run.vehicle.start(MISSION), 30.0)
        assert len(rec.commanded(ARM)) == 1
    finally:
        run.vehicle.close()


def test_a_refusal_s_reason_is_quoted_even_when_it_comes_well_after_the_ack(
        rec: Recording) -> None:
    # ArduCopter queues its texts behind the acknowledgement; on a slow or busy link they
    # can come a good while later. Here the reason comes 0.6 s after the FAILED.
    copter = rec.ap.copter
    late: list[int] = []

    def refuse(force: bool = False) -> int:
        late.append(copter.time_us + 600_000)
        return arducopter.FAILED
    copter.arm = refuse  # type: ignore[method-assign]
    step = rec.ap._step

    def stepping(dt_us: int) -> None:
        step(dt_us)
        if late and copter.time_us >= late[0]:
            late.clear()
            rec.ap._statustext(arducopter.CRITICAL, "Arm: Motors: Check frame class")
    rec.ap._step = stepping  # type: ignore[method-assign]
    run = _lockstep(rec)
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "arming refused by the autopilot: FAILED (Arm: Motors: Check frame class)")):
            run.call(lambda: run.vehicle.start(MISSION), 30.0)
    finally:
        run.vehicle.close()


def test_a_refusal_without_a_reason_says_so(rec: Recording) -> None:
    rec.ap.copter.arm = lambda force=False: arducopter.FAILED  # type: ignore[method-assign]
    run = _lockstep(rec)
    try:
        with pytest.raises(VehicleError, match=re.escape(
                "arming refused by the autopilot: FAILED (it gave no reason)")):
            run.call(lambda: run.vehicle.start(MISSION), 30.0)
    finally:
        run.vehicle.close()


def test_a_take_off_that_does_not_climb_fails_in_time_and_disarms_on_the_pad(
        rec: Recording) -> None:
    _no_climb(rec)
    run = _lockstep(rec, takeoff_timeout="5 s")
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        run.step(4.9)
        assert vehicle.failure() == ""  # not yet: 5 s on the vehicle's clock
        run.step(0.2)
        failure = run.call(vehicle.failure, 5.0)
        assert failure == ("the take-off did not climb to 9.1 m within 5 s (0.0 m of 9.1 m, "
                           "the autopilot says on the ground); disarmed again")
        assert not rec.ap.armed
        assert vehicle.failure() == failure  # it stays failed
        assert vehicle.cause() == failure
        assert rec.targets == []
    finally:
        vehicle.close()


def _live_run(rec: Recording, mission: Any = MISSION, **vehicle_params: Any
              ) -> tuple[Run, RunResult, list[str]]:
    events: list[str] = []
    run = Run(mission, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
        "connect": rec.url, **vehicle_params}), observers=[Callbacks(on_event=events.append)])
    return run, run.run(), events


def test_a_run_whose_take_off_does_not_climb_names_it_first() -> None:
    rec = Recording(position_sigma_m=0.0)  # the pad's height exactly, for the message
    _no_climb(rec)
    rec.ap.start(speed=2.0)
    try:
        _, result, _ = _live_run(rec, takeoff_timeout="2 s")
        assert not result.success
        assert result.reason == (
            "the take-off did not climb to 9.1 m within 2 s (0.0 m of 9.1 m, the autopilot "
            "says on the ground); disarmed again, in takeoff")
        assert not rec.ap.armed
    finally:
        rec.ap.close()


def test_the_autopilot_disarming_the_copter_during_the_take_off_is_named_with_its_words(
        ) -> None:
    rec = Recording(params={"DISARM_DELAY": 3.0})  # landed and idle for 3 s: disarmed
    _no_climb(rec)
    rec.ap.start(speed=5.0)
    try:
        _, result, _ = _live_run(rec)
        assert not result.success
        assert result.reason == ("the autopilot disarmed the copter during the take-off "
                                 "('Disarming motors'), in takeoff")
    finally:
        rec.ap.close()


SPEED = 30.0


def test_a_ground_station_failsafe_that_takes_the_copter_home_is_named_in_the_summary(
        ) -> None:
    # A ground station (system 255) is heard once in the search, then falls silent: after
    # FS_GCS_TIMEOUT ArduCopter says "GCS Failsafe", flies home in RTL, lands and disarms.
    # (The fence cannot be made to act here: ArduCopter drops a guided target outside it.)
    rec = Recording(params={"FS_GCS_ENABLE": 1.0, "FS_GCS_TIMEOUT": 2.0})
    rec.ap.start(speed=SPEED)
    heard = threading.Event()

    def ground_station_once(decision: Decision, run: Run) -> None:
        if run.engine.phase == "search" and not heard.is_set():
            heard.set()
            with rec.ap._lock:
                rec.ap.copter.heartbeat_from(255)
    try:
        events: list[str] = []
        run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink", vehicle_params={
            "connect": rec.url}),
            observers=[Callbacks(on_event=events.append, on_tick=ground_station_once)])
        result = run.run()
        assert heard.is_set()
        assert not result.success
        assert re.fullmatch(
            r"landed in \w+, before the mission was done: the autopilot's failsafe took the "
            r"copter to RTL \('GCS Failsafe'\); then the autopilot disarmed it on landing in "
            r"RTL \('Disarming motors'\)", result.reason), result.reason
        assert any(e.startswith("the autopilot's failsafe ('GCS Failsafe') has the vehicle "
                                "(RTL)") for e in events), "\n".join(events)
    finally:
        rec.ap.close()


def test_a_pilot_who_lands_the_copter_is_named_in_the_summary() -> None:
    rec = Recording()
    rec.ap.start(speed=SPEED)
    switched = threading.Event()

    def land_in_search(decision: Decision, run: Run) -> None:
        if run.engine.phase == "search" and not switched.is_set():
            switched.set()
            rec.ap.operator_mode("LAND")
    try:
        events: list[str] = []
        run = Run(MISSION, RunOptions(seed=0, vehicle="mavlink",
                                      vehicle_params={"connect": rec.url}),
                  observers=[Callbacks(on_event=events.append, on_tick=land_in_search)])
        result = run.run()
        assert not result.success
        assert re.fullmatch(
            r"landed in \w+, before the mission was done: the pilot took the copter to "
            r"LAND; then the autopilot disarmed it on landing in LAND \('Disarming motors'\)",
            result.reason), result.reason
        assert "the pilot has the vehicle (LAND): no setpoints until it is back in GUIDED and " \
               "resumed" in events
    finally:
        rec.ap.close()


def test_a_run_out_of_time_says_so_and_who_has_the_copter() -> None:
    short = dataclasses.replace(MISSION, mission_time_s=20.0)
    rec = Recording()
    rec.ap.start(speed=SPEED * 2)
    taken = threading.Event()

    def loiter(decision: Decision, run: Run) -> None:
        if run.engine.phase != "takeoff" and not taken.is_set():
            taken.set()
            rec.ap.operator_mode("LOITER")
    try:
        run = Run(short, RunOptions(seed=0, vehicle="mavlink",
                                    vehicle_params={"connect": rec.url}),
                  observers=[Callbacks(on_tick=loiter)])
        result = run.run()
        assert not result.success
        assert re.fullmatch(
            r"out of time in \w+: the run's limit passed \(the mission's 20 s and 90 s to "
            r"fly home\); the pilot took the copter to LOITER", result.reason), result.reason
    finally:
        rec.ap.close()


def test_lost_acknowledgements_are_tried_on_the_vehicle_s_clock() -> None:
    # Nothing is acknowledged: three tries of 0.3 s each, measured on the vehicle's clock,
    # which moves only while the vehicle waits on it.
    rec = Recording()
    rec.ap._ack = lambda *args: None  # type: ignore[method-assign]
    rec.ap.start(speed=SPEED)
    clock = ManualClock()
    vehicle = MavlinkVehicle(resolve_params(MavlinkVehicle.params_schema, {
        "connect": rec.url, "command_timeout": "0.3 s"}), clock=clock)
    sent: list[float] = []
    send = vehicle._send

    def noting(method: str, *args: Any, **kwargs: Any) -> bool:
        if method == "command_long_send":
            sent.append(clock.now())
        return send(method, *args, **kwargs)
    vehicle._send = noting  # type: ignore[method-assign]
    thread, box = _failing_in_thread(lambda: vehicle.connect(MISSION))
    try:
        deadline = time.monotonic() + 30.0
        while thread.is_alive():
            assert time.monotonic() < deadline
            heard = vehicle._heartbeat_wall > -math.inf  # the link is up: only acks are lost
            if heard and clock.blocked(thread):  # the vehicle waits on its clock: move it
                clock.advance(0.01)
            else:
                time.sleep(0.0005)
        assert "no acknowledgement from the autopilot after 3 tries of 0.3 s" in str(
            box.get("error"))
        assert len(sent) == 3
        gaps = [b - a for a, b in itertools.pairwise(sent)]
        assert gaps == pytest.approx([0.3, 0.3], abs=0.015)
    finally:
        vehicle.close()
        rec.ap.close()


def test_a_link_silent_for_link_timeout_is_lost_on_the_vehicle_s_clock(rec: Recording) -> None:
    run = _lockstep(rec, link_timeout="2 s")
    vehicle = run.vehicle
    seen: list[str] = []
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        run.until(lambda: not vehicle.taking_off, 20.0)
        run.silent = True  # the autopilot goes on; nothing of it reaches the vehicle
        run.step(1.7)  # its last heartbeat (5 Hz) came up to 0.2 s before: 1.9 s at most
        assert not any(e.startswith("link lost") for e in _events(vehicle, seen))
        run.step(0.6)
        assert any(e.startswith("link lost: no heartbeat for 2 s") for e in _events(vehicle, seen))
        assert vehicle.cause().startswith("the link is lost (no heartbeat for 2 s)")
    finally:
        vehicle.close()


def test_the_end_of_a_run_is_the_run_s_own_hand_over_not_the_pilot_s() -> None:
    rec = Recording()
    rec.ap.start(speed=SPEED)
    try:
        _, result, events = _live_run(rec)
        assert result.success, result.reason
        assert "the run is over: left in LOITER" in events
        assert not [e for e in events if re.search(r"\bpilot\b", e)], events
        assert rec.ap.mode == "LOITER"
    finally:
        rec.ap.close()


def test_the_wait_for_the_prearm_checks_is_skipped_when_arming_checks_are_off() -> None:
    # ARMING_CHECK 0: the pre-arm bit is present but not enabled; the EKF's flags decide.
    rec = Recording(params={"ARMING_CHECK": 0.0}, imu_settle_s=1000.0)
    run = _lockstep(rec)
    try:
        run.call(lambda: run.vehicle.start(MISSION), 30.0)
        assert rec.ap.armed
    finally:
        run.vehicle.close()
        rec.ap.close()


def test_a_pilot_who_takes_the_copter_before_it_arms_is_never_armed_over() -> None:
    rec = Recording(imu_settle_s=6.0)  # the launch waits for the gyros until 6 s
    run = _lockstep(rec)
    vehicle = run.vehicle
    thread, box = _failing_in_thread(lambda: vehicle.start(MISSION))
    try:
        guided_at = None
        while thread.is_alive():
            assert rec.ap.time_s < 30.0
            run.step()
            if guided_at is None and rec.ap.mode == "GUIDED":
                guided_at = rec.ap.time_s
            if guided_at is not None and rec.ap.time_s >= guided_at + 1.0 \
                    and rec.ap.mode == "GUIDED":
                rec.ap.operator_mode("LOITER")  # the pilot's switch, while it waits
        assert str(box.get("error")) == ("not arming: the pilot took the copter to LOITER "
                                         "during the launch")
        assert rec.commanded(ARM) == []
        assert not rec.ap.armed
    finally:
        vehicle.close()
        rec.ap.close()


def _flying_in(rec: Recording, mode: str) -> None:
    """Take the simulated copter off by other means and leave it flying in ``mode``."""
    ap = rec.ap
    for _ in range(100):  # 2 s: the EKF has its position, the sensors agree
        ap.step(0.02)
    assert ap.operator_mode("GUIDED")
    with ap._lock:
        assert ap.copter.arm() == arducopter.ACCEPTED
        assert ap.copter.takeoff(9.0) == arducopter.ACCEPTED
    for _ in range(1000):
        ap.step(0.02)
        if ap.copter.landed_state == arducopter.IN_AIR:
            break
    assert ap.copter.landed_state == arducopter.IN_AIR
    assert ap.operator_mode(mode)


def test_a_copter_already_flying_in_another_mode_is_taken_into_guided_without_a_take_off(
        ) -> None:
    rec = Recording()
    _flying_in(rec, "LOITER")
    run = _lockstep(rec, takeoff_timeout="3 s")
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        assert rec.ap.mode == "GUIDED"
        assert not vehicle.taking_off
        run.step(5.0)  # past the take-off timeout: there was no take-off to time out
        assert vehicle.failure() == ""
        assert rec.commanded(ARM) == []
        assert rec.commanded(22) == []  # MAV_CMD_NAV_TAKEOFF
        assert rec.ap.armed
        assert rec.ap.copter.landed_state == arducopter.IN_AIR
    finally:
        vehicle.close()
        rec.ap.close()


def test_a_hand_over_whose_acknowledgements_are_lost_still_hands_the_copter_over(
        rec: Recording) -> None:
    run = _lockstep(rec)
    vehicle = run.vehicle
    seen: list[str] = []
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        run.until(lambda: not vehicle.taking_off, 20.0)
        rec.ap._ack = lambda *args: None  # type: ignore[method-assign]
        why = run.call(vehicle.abort, 30.0)
        assert "no acknowledgement" in why
        run.until(lambda: rec.ap.mode == "RTL", 5.0)  # it went, unacknowledged
        run.step(1.0)
        assert not any("pilot" in e for e in _events(vehicle, seen)), seen
        sent = len(rec.targets)
        rec.ap.operator_mode("GUIDED")  # the pilot, later: no setpoints without resume()
        for _ in range(20):
            vehicle.command(Setpoint(0.0, 0.0, 10.0))
            run.step(0.1)
        assert len(rec.targets) == sent
    finally:
        vehicle.close()


def test_a_hand_over_that_cannot_be_made_says_so(rec: Recording) -> None:
    run = _lockstep(rec)
    vehicle = run.vehicle
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        run.until(lambda: not vehicle.taking_off, 20.0)
        handle = rec.ap._handle_command

        def no_mode_changes(msg: Any, is_int: bool) -> None:
            if int(msg.command) != 176:  # MAV_CMD_DO_SET_MODE: lost on the way
                handle(msg, is_int)
        rec.ap._handle_command = no_mode_changes  # type: ignore[method-assign]
        assert run.call(lambda: vehicle.emergency("interrupted"), 30.0) is False
        assert rec.ap.mode == "GUIDED"
        assert ("interrupted: could not leave it in LOITER (mode LOITER: no acknowledgement "
                "from the autopilot after 1 tries of 1.5 s): it is in GUIDED") in vehicle.events()
    finally:
        vehicle.close()


def test_a_lost_link_is_said_again_while_it_lasts_and_ends_the_run_after_link_lost_timeout(
        rec: Recording) -> None:
    run = _lockstep(rec, link_timeout="2 s", link_lost_timeout="20 s")
    vehicle = run.vehicle
    seen: list[str] = []
    try:
        run.call(lambda: vehicle.start(MISSION), 30.0)
        run.until(lambda: not vehicle.taking_off, 20.0)
        run.silent = True  # the autopilot dies: nothing more reaches the vehicle
        run.step(2.5)
        assert any(e.startswith("link lost: no heartbeat for 2 s") for e in _events(vehicle, seen))
        run.step(10.0)
        still = [e for e in _events(vehicle, seen) if e.startswith("link still lost")]
        assert len(still) == 1, seen  # said again 10 s after it was first said
        assert re.fullmatch(r"link still lost: no heartbeat for 1[23] s \(the run ends at "
                            r"20 s\)", still[0]), still
        assert vehicle.failure() == ""
        run.step(8.0)
        assert vehicle.failure() == ("the link was lost for 20 s (no heartbeat): the copter is "
                                     "its pilot's and its failsafes'")
        assert rec.ap.armed  # nothing was done to it: nothing can be, without a link
    finally:
        vehicle.close()
