"""Operator commands (AUT 11: start, hover, resume, abort, manual) on the mock vehicle.

Each run plays a script of commands at chosen times through the run's inbox, as the terminal
does, and asserts what the drone and the engine did.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field

import pytest
from scenario.harness import MISSION_PATH

from alligatr.engine.core import Decision
from alligatr.mission.model import Mission
from alligatr.operator import (
    COMMANDS,
    MAVLINK_COMMANDS,
    Inbox,
    Record,
    Request,
    from_mavlink,
    parse,
    read_terminal,
)
from alligatr.registry import PluginInfo, Registry
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.validation import load
from alligatr.vehicles.mock import MockVehicle


@functools.cache
def _mission() -> Mission:
    return load(MISSION_PATH)


@dataclass
class Played:
    result: RunResult
    run: Run
    records: list[Record] = field(default_factory=list)
    ticks: list[tuple[Decision, tuple[float, float, float], str]] = field(default_factory=list)


def _play(script: dict[float, str], options: RunOptions | None = None,
          before: list[str] | None = None) -> Played:
    """Fly seed 0 with ``script`` (tick time -> command) put in the inbox on those ticks."""
    pending = dict(script)
    ticks: list[tuple[Decision, tuple[float, float, float], str]] = []

    def on_tick(decision: Decision, run: Run) -> None:
        state = run.vehicle.state()
        ticks.append((decision, (state.x_m, state.y_m, state.z_m), state.mode))
        command = pending.pop(decision.time_s, None)
        if command is not None:
            run.inbox.put(Request(command, "terminal"))

    records: list[Record] = []
    run = Run(_mission(), options or RunOptions(seed=0),
              observers=[Callbacks(on_tick=on_tick, on_operator=records.append)])
    for command in before or []:
        run.inbox.put(Request(command, "terminal"))
    result = run.run()
    assert not pending, f"the run ended before {sorted(pending)}"
    return Played(result, run, records, ticks)


@functools.cache
def _hover_run() -> Played:
    return _play({40.0: "hover", 41.0: "hover", 60.0: "resume", 61.0: "resume"})


def test_hover_holds_the_drone_still_and_pauses_the_mission_until_resume() -> None:
    played = _hover_run()
    hover = [(d, pos) for d, pos, _ in played.ticks if 41.0 <= d.time_s <= 60.0]
    assert hover
    assert all(d.suspended.startswith("hovering") for d, _ in hover)
    assert all(d.setpoint == hover[0][0].setpoint for d, _ in hover)  # one hold, every tick
    x0, y0, z0 = hover[-1][1]
    for d, (x, y, z) in hover[6:]:  # braking done within three seconds
        assert math.dist((x, y, z), (x0, y0, z0)) < 0.3, d.time_s
    assert not [c for c in played.result.changes if 40.5 < c.time_s <= 60.0]
    assert played.result.success  # and it went on to complete the mission


def test_each_hover_command_is_recorded_with_what_came_of_it() -> None:
    records = _hover_run().records
    assert [(r.command, r.accepted) for r in records] == [
        ("hover", True), ("hover", False), ("resume", True), ("resume", False)]
    assert records[0].outcome.startswith("holding at (")
    assert records[1].outcome == "hovering already: resume to go on"
    assert records[3].outcome == "nothing to resume: the mission is flying"
    assert records[0].time_s == pytest.approx(40.5)  # carried out on the next tick
    assert _hover_run().result.operator == tuple(records)


def test_manual_hands_the_copter_over_and_resume_takes_it_back() -> None:
    played = _play({80.0: "manual", 90.0: "resume"})
    during = [(d, mode) for d, _, mode in played.ticks if 81.0 <= d.time_s <= 90.0]
    assert during
    assert all(mode == "LOITER" and d.setpoint is None for d, mode in during)
    assert all("pilot has it" in d.suspended for d, _ in during)
    after = [(d, mode) for d, _, mode in played.ticks if d.time_s > 91.0]
    assert after[0][1] == "GUIDED"
    assert after[0][0].setpoint is not None
    assert [r.accepted for r in played.records] == [True, True]
    assert played.result.success


def test_abort_lands_on_the_pad_and_ends_the_run() -> None:
    played = _play({150.0: "abort", 151.0: "hover", 152.0: "resume"})
    result = played.result
    assert result.aborted
    assert not result.success
    assert result.reason.startswith("aborted by the operator in ")
    state = played.run.vehicle.state()
    hx, hy = _mission().field.home_m
    assert not state.armed
    assert math.hypot(state.x_m - hx, state.y_m - hy) < 0.5
    assert [(r.command, r.accepted) for r in played.records] == [
        ("abort", True), ("hover", False), ("resume", False)]
    assert played.records[1].outcome == "the mission has been aborted"
    # the engine sent nothing after the abort: the autopilot had it
    assert all(mode == "RTL" for d, _, mode in played.ticks if d.time_s > 150.5)


def test_start_is_refused_once_flying_and_wait_start_waits_for_it() -> None:
    played = _play({10.0: "start"})
    assert played.records[0].outcome == "the mission is flying already"
    waited = _play({}, RunOptions(seed=0, wait_start=True), before=["hover", "start"])
    assert [(r.command, r.accepted) for r in waited.records] == [("hover", False),
                                                                 ("start", True)]
    assert waited.result.success


def test_abort_before_the_start_flies_nothing() -> None:
    played = _play({}, RunOptions(seed=0, wait_start=True), before=["abort"])
    assert played.result.aborted
    assert not played.ticks
    assert played.result.reason == "aborted by the operator in takeoff"


@pytest.mark.parametrize(("line", "command"), [
    ("hover", "hover"), ("  Hover\n", "hover"), ("h", "hover"), ("res", "resume"),
    ("a", "abort"), ("m", "manual"), ("s", "start"), ("", None)])
def test_a_terminal_line_names_a_command_or_a_unique_prefix(line: str,
                                                            command: str | None) -> None:
    assert parse(line) == command


def test_a_line_that_names_no_command_says_which_there_are(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="unknown command 'land': the commands are start, "):
        parse("land")
    monkeypatch.setitem(COMMANDS, "stop", "")  # type: ignore[index]
    with pytest.raises(ValueError, match="'st' could be start or stop: type more of it"):
        parse("st")


def test_the_mavlink_mapping() -> None:
    assert from_mavlink(300, 0.0) == "start"
    assert from_mavlink(193, 0.0) == "hover"
    assert from_mavlink(193, 1.0) == "resume"
    assert from_mavlink(20, 0.0) == "abort"
    assert from_mavlink(92, 0.0) == "manual"
    assert from_mavlink(92, 1.0) == "resume"
    assert from_mavlink(400, 1.0) is None  # arming is the autopilot's, not ours
    assert set(MAVLINK_COMMANDS.values()) == set(COMMANDS)


def test_the_inbox_hands_requests_over_once_in_order() -> None:
    inbox = Inbox()
    assert not inbox.wait(0.0)
    inbox.put(Request("hover", "terminal"))
    inbox.put(Request("resume", "gcs 255/190"))
    assert inbox.wait(0.0)
    assert [r.command for r in inbox.take()] == ["hover", "resume"]
    assert inbox.take() == []
    assert not inbox.wait(0.0)


def test_the_terminal_reader_answers_bad_lines_and_stops_at_the_end() -> None:
    import io

    raw = io.BytesIO(b"hover\n\xff\xfe\nbogus\n\nres\n")
    stream = io.TextIOWrapper(raw, encoding="utf-8")
    inbox, said = Inbox(), []
    thread = read_terminal(stream, inbox, said.append)
    thread.join(timeout=5.0)
    assert not thread.is_alive()  # it ended at the end of the input
    assert [(r.command, r.source) for r in inbox.take()] == [("hover", "terminal"),
                                                            ("resume", "terminal")]
    assert said[0].startswith("unknown command '\ufffd\ufffd': the commands are start")
    assert said[1].startswith("unknown command 'bogus'")


def test_commands_that_come_with_the_start_are_carried_out_on_the_first_tick() -> None:
    played = _play({}, RunOptions(seed=0, wait_start=True), before=["start", "hover"])
    assert [(r.command, r.accepted) for r in played.records[:2]] == [("start", True),
                                                                     ("hover", True)]
    assert played.records[1].time_s == 0.0  # the first tick


def test_hover_is_refused_while_the_pilot_has_the_copter() -> None:
    played = _play({80.0: "manual", 81.0: "hover", 90.0: "resume"})
    hover = played.records[1]
    assert (hover.command, hover.accepted) == ("hover", False)
    assert hover.outcome.startswith("nothing to hold: the vehicle is in LOITER")
    assert played.result.success


def test_a_plugins_repeated_faults_reach_the_ground_stations_counted_not_one_by_one() -> None:
    class Raises:
        def start(self, ctx: object) -> None:
            pass

        def step(self, ctx: object) -> object:
            raise ZeroDivisionError("division by zero")

        def stop(self) -> None:
            pass

    texts: list[tuple[float, str, str]] = []

    class Heard(MockVehicle):  # the mock with a ground link: what the ground stations hear
        def status(self, text: str, severity: str = "info") -> None:
            texts.append((run.time_us / 1e6, text, severity))

        def operator_requests(self) -> list[object]:
            return []

        def telemetry(self, values: object) -> None:
            pass

    class Plugins(Registry):
        def load(self, info: PluginInfo) -> type:
            return Heard if info.kind == "vehicles" else super().load(info)

    run = Run(_mission(), RunOptions(seed=2), Plugins())  # last faults not yet told
    run.engine.motions["search"] = Raises()
    result = run.run()
    faults = [(t, text) for t, text, severity in texts if text.startswith("fault ")]
    assert all(severity == "warning" for _, text, severity in texts
               if text.startswith("fault "))
    assert faults[0][1] == "fault lawnmower.step: ZeroDivisionError: division by zero"
    periodic = [(t, text) for t, text in faults[1:] if text.endswith(" since)")]
    assert periodic  # the search lasted long enough for more than one
    times = [t for t, _ in [faults[0], *periodic]]
    assert all(b - a >= 10.0 for a, b in itertools.pairwise(times))  # one per 10 s
    # every fault is told once: the first, those counted with each later one, and the rest
    told = 1 + sum(1 + int(text.rsplit("(+", 1)[1].split()[0]) for _, text in periodic)
    rest = [text for _, text in faults if text.endswith(" more since the last")]
    assert len(rest) == 1  # at the end of the run
    told += sum(int(text.split(": ", 1)[1].split()[0]) for text in rest)
    assert told == result.faults["lawnmower"]
