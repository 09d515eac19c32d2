"""The dashboard's board: a flight's records in, the page's frames out, true to the flight.

The board is fed the records of real mock flights (recorded in-process, as the CLI records
them) and checked against what the run itself knew: the guard values it shows are the
engine's (the first true one is the proposal the engine recorded), the event log holds every
phase change in order, the estimates are the data package's, a camera's footprint is the
pinhole's geometry, and a suspension is said plainly.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import pytest

from alligatr.dashboard import recorded_frames as _recorded_frames
from alligatr.dashboard.board import Board, footprint, layout
from alligatr.flightdata.format import to_camera
from alligatr.flightdata.package import read_package
from alligatr.flightdata.reader import read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.perception.camera import CameraModel
from alligatr.run import Run, RunOptions
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")


@functools.cache
def _flight(seed: int, folder: str) -> Path:
    path = Path(folder) / f"seed-{seed}.mcap"
    recorder = Recorder(path)
    Run(MISSION, RunOptions(seed=seed), observers=[recorder]).run()
    return path


@functools.cache
def recorded_frames(path: str) -> tuple:
    """A flight's frames, read once per flight for every test that looks at them."""
    return _recorded_frames(path)


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    folder = str(tmp_path_factory.mktemp("flights"))
    return {seed: _flight(seed, folder) for seed in (0, 1)}


def _fed(path: Path) -> tuple[Board, list[tuple[dict, dict]]]:
    """The board after each tick of the flight, with the tick's record."""
    flight = read_flight(path)
    board = Board(MISSION)
    ticks = []
    for r in flight.records:
        board.apply(r.topic, r.data)
        if r.topic == "/tick":
            ticks.append((r.data, {"guards": list(board.guards), "phase": board.phase}))
    return board, ticks


@pytest.mark.parametrize("seed", [0, 1])
def test_the_first_true_guard_shown_is_the_proposal_the_engine_made(flights, seed):
    _, ticks = _fed(flights[seed])
    checked = 0
    for tick, shown in ticks:
        if tick["suspended"] or tick["changes"]:
            continue  # (after a change the page shows the new phase's guards)
        first = next((g for g in shown["guards"] if g["value"] is True), None)
        proposal = tick["proposal"]
        if proposal is None:
            assert first is None, tick["time_s"]
        else:
            assert first is not None, tick["time_s"]
            assert (first["to"], first["when"]) == (proposal["dest"], proposal["when"])
        checked += 1
    assert checked > 500


def test_each_guard_row_carries_the_signals_it_reads_with_their_values(flights):
    _, ticks = _fed(flights[0])
    tick, shown = next((t, s) for t, s in ticks if s["phase"] == "coarse"
                       and not t["changes"])
    [row] = [g for g in shown["guards"] if g["to"] == "fine"]
    assert row["when"] == "focus.coarse_done"
    assert row["signals"] == [["focus.coarse_done", tick["signals"]["focus.coarse_done"]]]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_event_log_holds_every_phase_change_in_order(flights, seed):
    board, ticks = _fed(flights[seed])
    changes = [f"{c['source']} -> {c['dest']}: {c['reason']}"
               for tick, _ in ticks for c in tick["changes"]]
    logged = [e["text"].removesuffix(" (safety)") for e in board.events if e["kind"] == "phase"]
    assert logged == changes
    assert len(changes) >= 8
    assert board.events[-1]["kind"] == "mission"
    assert "SUCCESS" in board.events[-1]["text"]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_last_frame_has_the_data_packages_estimates(flights, seed):
    _, frames, warnings = recorded_frames(str(flights[seed]))
    assert warnings == []
    last = frames[-1]
    assert last["ended"]["success"] is True
    assert last["status"]["kind"] == "ended"
    package = read_package(str(flights[seed]))
    compared = 0
    for target in package.targets:
        for kind, data in target.kinds.items():
            shown = last["targets"][target.name]["estimates"].get(kind)
            if data.found is None:
                assert shown is None
                continue
            est = data.found.estimate
            assert shown["x_m"] == pytest.approx(est.x_m, abs=1e-9)
            assert shown["y_m"] == pytest.approx(est.y_m, abs=1e-9)
            assert shown["two_drms_m"] == pytest.approx(est.two_drms_m, abs=1e-9)
            compared += 1
    assert compared == 6


def test_frames_come_one_per_tick_and_move_forward_in_time(flights):
    _, frames, _ = recorded_frames(str(flights[0]))
    ticks = [r for r in read_flight(flights[0]).records if r.topic == "/tick"]
    assert len(frames) == len(ticks) + 1  # and the flight's end
    times = [f["time_s"] for f in frames]
    assert times == sorted(times)
    phases = {f["phase"] for f in frames}
    assert {"takeoff", "search", "coarse", "fine", "joint", "complete"} <= phases


def test_data_gathered_grows_to_the_thresholds(flights):
    _, frames, _ = recorded_frames(str(flights[0]))
    last = frames[-1]["targets"]
    for name in MISSION.targets:
        assert last[name]["data_s"]["coarse"] >= MISSION.collection.coarse_s
        assert last[name]["data_s"]["fine"] >= MISSION.collection.fine_s
    mid = frames[len(frames) // 4]["targets"]
    assert any(mid[n]["data_s"]["coarse"] < last[n]["data_s"]["coarse"] for n in last)


def test_the_track_keeps_the_recent_two_minutes_coloured_by_phase(flights):
    _, frames, _ = recorded_frames(str(flights[0]))
    last = frames[-2]  # the last tick
    phases = list(MISSION.phases)
    indexes = {p[2] for p in last["track"]}
    assert indexes <= set(range(len(phases)))
    assert len(last["track"]) <= 2 * 120 + 1  # 2 Hz over 120 s
    assert len({phases[i] for i in indexes}) >= 2


def _camera() -> dict:
    return to_camera(CameraModel.from_fov(2304, 1296, math.radians(102), math.radians(67)))


def test_a_level_cameras_footprint_is_its_field_of_view_on_the_ground():
    pose = {"x_m": 10.0, "y_m": 20.0, "altitude_m": 12.0, "roll_rad": 0.0, "pitch_rad": 0.0,
            "yaw_rad": math.pi / 2}  # nose north
    corners = footprint(_camera(), pose)
    xs, ys = [c[0] for c in corners], [c[1] for c in corners]
    wide = 2 * 12.0 * math.tan(math.radians(51))
    narrow = 2 * 12.0 * math.tan(math.radians(33.5))
    spans = sorted([max(xs) - min(xs), max(ys) - min(ys)])
    assert spans == pytest.approx(sorted([wide, narrow]), abs=0.02)
    assert sum(xs) / 4 == pytest.approx(10.0, abs=0.01)
    assert sum(ys) / 4 == pytest.approx(20.0, abs=0.01)


def test_a_tilted_camera_sees_further_on_the_side_it_tilts_to():
    level = {"x_m": 0.0, "y_m": 0.0, "altitude_m": 12.0, "roll_rad": 0.0, "pitch_rad": 0.0,
             "yaw_rad": 0.0}
    rolled = {**level, "roll_rad": 0.2}
    a, b = footprint(_camera(), level), footprint(_camera(), rolled)
    assert a != b
    assert sum(c[1] for c in a) / 4 == pytest.approx(0.0, abs=0.01)
    assert abs(sum(c[1] for c in b) / 4) > 1.0


def test_no_footprint_on_the_ground_or_looking_at_the_horizon():
    pose = {"x_m": 0.0, "y_m": 0.0, "altitude_m": 0.0, "roll_rad": 0.0, "pitch_rad": 0.0,
            "yaw_rad": 0.0}
    assert footprint(_camera(), pose) is None
    assert footprint(_camera(), {**pose, "altitude_m": 10.0, "pitch_rad": 1.4}) is None


def _tick(time_s: float, suspended: str = "", **extra: object) -> dict:
    return {"time_s": time_s, "phase": "search", "focus": None, "suspended": suspended,
            "proposal": None, "vote": [], "changes": [], "faults": [], "data_s": {},
            "joint_s": 0.0, "collected": {}, "hovering": False, "signals": {}, **extra}


def _state(time_s: float, mode: str = "GUIDED") -> dict:
    return {"tick_s": time_s, "state": {
        "time_s": time_s, "x_m": 1.0, "y_m": 2.0, "z_m": 12.0, "vx_mps": 0.0, "vy_mps": 0.0,
        "yaw_rad": 0.0, "armed": True, "mode": mode, "guided": mode == "GUIDED"}}


@pytest.mark.parametrize(("why", "kind", "words"), [
    ("the vehicle is in LOITER, not the guided mode: the pilot has it", "pilot",
     "SUSPENDED: the pilot has the copter"),
    ("telemetry is 3.2 s old", "link", "LINK LOST"),
    ("no telemetry yet", "link", "LINK LOST"),
    ("hovering: the operator paused the mission", "hover", "HOVERING"),
])
def test_a_suspension_is_said_plainly_and_logged(why, kind, words):
    board = Board(MISSION)
    board.apply("/telemetry", _state(1.0))
    board.apply("/tick", _tick(1.0))
    assert board.status()["kind"] == "flying"
    board.apply("/tick", _tick(1.5, why))
    status = board.status()
    assert status["kind"] == kind
    assert words in status["text"]
    assert board.events[-1]["text"] == f"suspended: {why}"
    assert all(g["value"] is None for g in board.guards)  # nothing is evaluated meanwhile
    board.apply("/tick", _tick(2.0))
    assert board.status()["kind"] == "flying"
    assert board.events[-1]["text"] == "the mission flies again"


def test_the_link_age_is_the_ticks_time_less_the_telemetrys():
    board = Board(MISSION)
    board.apply("/telemetry", {**_state(10.0), "tick_s": 12.5})
    assert board.frame()["link_age_s"] == pytest.approx(2.5)


def test_operator_commands_faults_and_vehicle_events_reach_the_log():
    board = Board(MISSION)
    board.apply("/operator", {"time_s": 3.0, "command": "hover", "source": "dashboard 127.0.0.1",
                              "accepted": True, "outcome": "holding", "phase": "search"})
    board.apply("/fault", {"time_s": 4.0, "line": "blob.detect: boom"})
    board.apply("/vehicle/event", {"time_s": 5.0, "line": "mode LOITER: the pilot took over"})
    kinds = [(e["kind"], e["text"]) for e in board.events]
    assert kinds == [("operator", "hover from dashboard 127.0.0.1: done: holding"),
                     ("fault", "blob.detect: boom"),
                     ("vehicle", "mode LOITER: the pilot took over")]
    assert [e["seq"] for e in board.events] == [1, 2, 3]


def test_unknown_topics_are_ignored():
    board = Board(MISSION)
    board.apply("/no/such/topic", {"x": 1})
    assert board.frame()["events"] == []


def test_the_layout_has_the_field_phases_and_thresholds():
    out = layout(MISSION, diagram_svg="<svg/>")
    assert out["field"]["width_m"] == pytest.approx(45.72)
    assert out["field"]["home_m"] == pytest.approx([-9.144, -9.144])
    assert [p["name"] for p in out["phases"]] == list(MISSION.phases)
    assert out["thresholds_s"] == {"coarse": 60.0, "fine": 30.0, "joint": 20.0}
    assert out["required_two_drms_m"] == {"coarse": 2.0, "fine": 1.0, "joint": 1.0}
    assert out["diagram_svg"] == "<svg/>"
