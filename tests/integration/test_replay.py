"""Replay: a recorded flight flown again through the tracker and the engine is the flight.

Flights are recorded in-process (a :class:`Recorder` observing a :class:`Run`, as the CLI
records them) and replayed with :func:`alligatr.flightdata.replay.replay` and with
``alligatr-fsm replay`` (``alligatr.cli.main``, in-process): under their own mission every
tick, every phase change and every datum are the flight's; under an edited mission the
replay says where, and why, it parts from the flight; on recorded frames or a video the
mission's detectors run again. Bad inputs are one precise line and a non-zero exit code.
"""

from __future__ import annotations

import base64
import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from support import with_tracking

from alligatr.cli import main
from alligatr.engine.core import Decision
from alligatr.flightdata.format import CHANNELS
from alligatr.flightdata.reader import FlightFile, read_flight
from alligatr.flightdata.recorder import Recorder
from alligatr.flightdata.replay import Recording, replay
from alligatr.flightdata.writer import FlightWriter
from alligatr.mission.model import Mission
from alligatr.operator import Request
from alligatr.run import Callbacks, Run, RunOptions, RunResult
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = ROOT / "missions" / "alligatr.yaml"

# A mission of one camera at 2 Hz, which sees both vehicles of seed 3 within its 30 s: a
# flight on rendered frames that is short to draw and to run the detectors on again.
RENDERED = """\
mission: rendered
format: 1
field: {size: [150 ft, 150 ft], altitude: [30 ft, 60 ft], home: [-30 ft, -30 ft]}
targets: {rgv_a: {marker: 1}, rgv_b: {marker: 2}}
sensors:
  primary:
    resolution: [2304, 1296]
    fov: [102 deg, 67 deg]
    rate: 2 Hz
    detector: [{use: aruco, dictionary: DICT_4X4_50}, blob]
localizer: [{use: aruco_scale, marker_size: 30 cm}, pinhole]
collection: {coarse: 10 s, fine: 5 s, joint: 5 s}
limits: {mission_time: 30 s, then: done}
initial: takeoff
final: [done]
phases:
  takeoff:
    motion: {use: climb, altitude: 30 ft}
    transitions:
      - to: search
        when: drone.in_band
  search:
    motion: {use: lawnmower, sensor: primary, altitude: 50 ft}
    transitions:
      - to: done
        when: rgv_a.seen and rgv_b.seen
  done: {motion: {use: return_home, altitude: 30 ft}}
"""


@functools.cache
def _mission() -> Mission:
    return load(MISSION)


@dataclass
class Flown:
    path: Path
    result: RunResult
    flight: FlightFile


def _fly(path: Path, seed: int, script: dict[float, str] | None = None,
         mission: Mission | None = None) -> Flown:
    """Fly the reference mission (or ``mission``), recorded; ``script`` puts commands in
    the inbox at those ticks."""
    pending = dict(script or {})

    def on_tick(decision: Decision, run: Run) -> None:
        command = pending.pop(decision.time_s, None)
        if command is not None:
            run.inbox.put(Request(command, "terminal"))

    recorder = Recorder(path)
    result = Run(mission or _mission(), RunOptions(seed=seed),
                 observers=[Callbacks(on_tick=on_tick), recorder]).run()
    assert not pending, f"the flight ended before {sorted(pending)}"
    assert recorder.error == ""
    return Flown(path, result, read_flight(path))


# The flights replayed: the reference mission's seeds 0 and 5, which complete it, and seed 1
# under a 2 min limit, which ends it (a failed mission, and a shorter flight than seed 2's,
# which fails by its 8 min limit).
LIMITED = "seed1-limited"
FLIGHTS = [0, 5, LIMITED]


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Callable[[int | str], Flown]:
    """Each flight's recording, flown once for the module."""
    folder = tmp_path_factory.mktemp("replayed")
    cache: dict[int | str, Flown] = {}

    def flight(which: int | str) -> Flown:
        if which not in cache:
            path = folder / f"{which}.mcap"
            if which == LIMITED:
                text = MISSION.read_text()
                assert text.count("mission_time: 8 min") == 1
                limited = folder / "limited.yaml"
                limited.write_text(text.replace("mission_time: 8 min", "mission_time: 2 min"))
                cache[which] = _fly(path, 1, mission=load(limited))
            else:
                assert isinstance(which, int)
                cache[which] = _fly(path, which)
        return cache[which]

    return flight


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short flight on rendered frames, its frames recorded at 2 Hz, through the CLI."""
    folder = tmp_path_factory.mktemp("rendered")
    mission = folder / "rendered.yaml"
    mission.write_text(RENDERED)
    path = folder / "rendered.mcap"
    code = main(["run", str(mission), "--camera", "render", "--record-frames", "2Hz",
                 "--record", str(path), "--seed", "3", "--quiet"])
    assert code in (0, 1)  # (the time limit ends it: a failed mission, a whole flight)
    return path


def _summary(result: RunResult) -> tuple[object, ...]:
    # (not the reason, which test_a_replayed_failure_says_the_flight_s_reason compares)
    return (result.success, result.final_phase, result.phases,
            [(c.source, c.dest, c.time_s, c.reason) for c in result.changes],
            [(t.name, t.data_s, t.estimates, t.observations) for t in result.targets],
            result.operator, result.suspended)


@pytest.mark.parametrize("which", FLIGHTS)
def test_a_replay_is_its_flight_tick_for_tick(flown: Callable[[int | str], Flown],
                                              which: int | str) -> None:
    f = flown(which)
    assert f.flight.complete
    assert f.flight.warnings == []
    found = replay(Recording.of(f.flight))
    assert found.divergence is None
    assert found.ticks == found.recorded_ticks == len(f.flight.topic("/tick"))
    assert found.matched == found.ticks
    assert found.same_data
    assert found.identical
    # the replayed run's own result: the flight's phases, changes, data and estimates
    assert _summary(found.result) == _summary(f.result)
    if f.result.success:
        assert found.result.reason == f.result.reason


def test_a_flight_recorded_before_observations_had_a_heading_still_replays_identically(
        flown: Callable[[int | str], Flown]) -> None:
    f = flown(0)
    old = read_flight(f.path)
    for record in old.records:  # as alligatr recorded them before it placed headings
        if record.topic == "/observations":
            for observation in record.data["observations"]:
                del observation["heading_rad"]
    recording = Recording.of(old)
    assert not recording.has_headings
    assert Recording.of(f.flight).has_headings

    found = replay(recording)

    assert found.identical
    assert any(o.heading_rad is not None for track in found.run.tracker.tracks.values()
               for obs in track.collected.values() for o in obs)


def test_a_replayed_failure_says_the_flight_s_reason(
        flown: Callable[[int | str], Flown]) -> None:
    f = flown(LIMITED)
    assert not f.result.success
    assert f.result.reason == "the time limit ended the mission before it was done"
    found = replay(Recording.of(f.flight))
    assert found.result.reason == f.result.reason


def test_an_edited_mission_diverges_where_its_guard_first_decides_otherwise(
        flown: Callable[[int | str], Flown], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    f = flown(0)
    text = MISSION.read_text()
    assert text.count("  coarse: 60 s\n") == 1
    edited = tmp_path / "coarse45.yaml"
    edited.write_text(text.replace("  coarse: 60 s\n", "  coarse: 45 s\n"))
    # Where the edited guard first holds: the first tick in coarse with 45 s of the focus's
    # coarse data; the vote (3 of the last 5) takes it two ticks later.
    mission = _mission()
    assert (mission.planner.vote_window, mission.planner.vote_majority) == (5, 3)
    ticks = [t.data for t in f.flight.topic("/tick")]
    first = next(i for i, t in enumerate(ticks) if t["phase"] == "coarse"
                 and (t.get("signals") or {}).get("focus.coarse_time", 0.0) >= 45.0)
    assert [t["phase"] for t in ticks[first:first + 3]] == ["coarse"] * 3
    assert all(t["vote"][-3:] == [None, None, None] for t in ticks[first:first + 3])
    at = ticks[first + 2]["time_s"]

    code = main(["replay", str(f.path), "--mission", str(edited), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert err == ""
    lines = out.splitlines()
    n = len(ticks)
    assert lines[0] == (f"replay of {f.path} under mission {edited}: {n} ticks replayed, "
                        f"{n} recorded")
    assert lines[1] == (f"  diverges at {at:.1f} s: the flight went nowhere, the replay "
                        "coarse -> fine: focus.coarse_done")
    assert lines[2] == "    flight: in coarse"
    assert lines[3] == "    replay: in fine, took coarse -> fine: focus.coarse_done"
    assert lines[4] == "    guard coarse -> fine: focus.coarse_done"
    assert lines[5] == "      focus.coarse_done: flight false, replay true"
    assert lines[6].startswith("  from there on the replay flies the flight's recorded")


def test_a_flight_with_operator_commands_replays_identically(tmp_path: Path) -> None:
    script = {40.0: "hover", 41.0: "hover", 60.0: "resume", 61.0: "resume",
              150.0: "manual", 160.0: "resume"}
    f = _fly(tmp_path / "operated.mcap", 7, script)
    commands = [(r.data["command"], r.data["accepted"]) for r in f.flight.topic("/operator")]
    assert commands == [("hover", True), ("hover", False), ("resume", True),
                        ("resume", False), ("manual", True), ("resume", True)]
    assert f.result.suspended  # the hover and the pilot's time are the flight's
    found = replay(Recording.of(f.flight))
    assert found.identical, found.divergence
    assert found.result.operator == f.result.operator
    assert _summary(found.result) == _summary(f.result)


def test_a_flight_replays_with_the_tracker_settings_its_mission_declared(tmp_path: Path) -> None:
    section = "tracking:\n  lost_after: 1.5 s\n  stopped_below: 0.25 m/s\n  hysteresis: 1.5 s\n\n"
    text = with_tracking(section).replace("mission_time: 8 min", "mission_time: 2 min")
    declared = tmp_path / "tracking.yaml"
    declared.write_text(text)
    f = _fly(tmp_path / "tracking.mcap", 1, mission=load(declared))
    found = replay(Recording.of(f.flight))  # under the mission the flight recorded
    assert found.identical, found.divergence
    settings = found.run.tracker.settings
    assert (settings.lost_after_s, settings.stopped_below_mps, settings.hysteresis_s) == (
        1.5, 0.25, 1.5)
    assert _summary(found.result) == _summary(f.result)


def test_the_cli_says_a_replay_is_identical(rendered: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["replay", str(rendered), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    n = len(read_flight(rendered).topic("/tick"))
    assert out.splitlines() == [
        f"replay of {rendered} under the flight's own mission: {n} ticks replayed, {n} "
        "recorded",
        "  identical: every tick's phase and transitions, and every target's data, are the "
        "flight's"]


def test_replay_with_frames_runs_the_detectors_on_the_recorded_frames(
        rendered: Path, capsys: pytest.CaptureFixture[str]) -> None:
    flight = read_flight(rendered)
    assert len(flight.topic("/frame")) >= 40  # 2 Hz over the flight
    n = len(flight.topic("/tick"))
    code = main(["replay", str(rendered), "--frames", "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert out.splitlines()[0] == (
        f"replay of {rendered} under the flight's own mission, detectors run again on the "
        f"recorded frames: {n} ticks replayed, {n} recorded")
    # the detectors found on the recorded frames what the flight's found on its own
    found = replay(Recording.of(flight), frames="recorded")
    seen = {name: found.run.tracker.tracks[name].seen for name in ("rgv_a", "rgv_b")}
    last = flight.topic("/tick")[-1].data["signals"]
    assert seen == {"rgv_a": last["rgv_a.seen"], "rgv_b": last["rgv_b.seen"]}
    assert any(seen.values())  # (seed 3 sees both: the detectors did find something)


def test_replay_with_a_video_runs_the_detectors_on_its_frames(
        rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import cv2
    import numpy as np

    frames = read_flight(rendered).topic("/frame")
    video = tmp_path / "flight.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 2.0, (1280, 720))
    assert writer.isOpened()
    try:
        for f in frames:
            image = cv2.imdecode(np.frombuffer(base64.b64decode(f.data["data"]), np.uint8),
                                 cv2.IMREAD_COLOR)
            assert image.shape == (720, 1280, 3)
            writer.write(image)
    finally:
        writer.release()
    n = len(read_flight(rendered).topic("/tick"))
    code = main(["replay", str(rendered), "--frames", str(video), "--video-start",
                 str(frames[0].time_s), "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert out.splitlines()[0] == (
        f"replay of {rendered} under the flight's own mission, detectors run again on "
        f"{video}: {n} ticks replayed, {n} recorded")


# -- bad inputs: one line, a non-zero exit, no traceback


def _refused(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["replay", *args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert "internal error" not in err
    assert out == ""
    return code, err


def test_a_missing_flight_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "nope.mcap"
    assert _refused(capsys, str(path)) == (2, (
        f"alligatr-fsm replay: {path}: no such file (give the path of a flight file, the "
        ".mcap a run records)\n"))


def test_a_text_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("hello\nworld\n")
    code, err = _refused(capsys, str(path))
    assert code == 2
    assert err == (f"alligatr-fsm replay: {path} is not a flight file: it is a text file "
                   "(starting 'hello'), and an MCAP file starts with its magic, \\x89MCAP0 "
                   "(give the .mcap file a run records)\n")


def test_a_flight_of_another_format_version_is_refused(
        rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    start = read_flight(rendered).topic("/flight/start")[0].data
    path = tmp_path / "v99.mcap"
    with FlightWriter(path, CHANNELS) as w:
        w.put("/flight/start", 0.0, {**start, "version": 99}, urgent=True)
    assert read_flight(path).complete
    code, err = _refused(capsys, str(path))
    assert code == 2
    assert err == (f"alligatr-fsm replay: {path}: a flight of format 'alligatr-flight' version "
                   "99; this alligatr reads 'alligatr-flight' version 1: replay it with the "
                   "alligatr that flew it\n")


@pytest.mark.parametrize("frames", [[], ["--frames"]])
def test_video_start_without_a_video_is_a_usage_error(
        rendered: Path, frames: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert _refused(capsys, str(rendered), *frames, "--video-start", "3") == (
        2, "alligatr-fsm replay: --video-start is for --frames VIDEO, a finite number of "
        "seconds\n")


def test_frames_of_a_flight_that_recorded_none_are_refused(
        rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "detections.mcap"
    code = main(["run", str(rendered.parent / "rendered.yaml"), "--record", str(path),
                 "--seed", "3", "--quiet"])
    capsys.readouterr()
    assert code in (0, 1)
    code, err = _refused(capsys, str(path), "--frames")
    assert code == 2
    lines = err.splitlines()
    assert lines[-1].startswith(f"alligatr-fsm replay: {path}: no frames recorded (fly with "
                                "--record-frames 2Hz and --camera render")
    assert lines[-1].endswith(", or give a video: --frames VIDEO")


def test_an_invalid_mission_is_not_replayed(rendered: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text(RENDERED.replace("when: drone.in_band", "when: drone.in_bnd"))
    code, err = _refused(capsys, str(rendered), "--mission", str(broken))
    assert code == 1
    lines = err.splitlines()
    assert lines[0].startswith(f"{broken}:")  # the diagnostic, located
    assert "drone.in_bnd" in err
    assert lines[-1].startswith(f"{broken}: invalid: 1 error")
    assert lines[-1].endswith("; nothing replayed")


def test_a_missing_mission_is_not_replayed(rendered: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _refused(capsys, str(rendered), "--mission", str(tmp_path / "nope.yaml"))
    assert code == 1
    assert err.splitlines()[-1].endswith("; nothing replayed")
