"""Runs end to end: on rendered frames, and with a plugin that fails on every call."""

from __future__ import annotations

import math
from pathlib import Path

from alligatr.engine.runner import RunOptions, SimulatedRun
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]


def test_rendered_frames_find_a_vehicle_by_its_marker_and_trail_it() -> None:
    # Seed 3 finds its first vehicle about 15 s in. Every frame of both cameras is drawn at
    # 1280 x 720 and goes through the mission's own detectors ([aruco, blob] and aruco).
    mission = load(ROOT / "missions" / "alligatr.yaml")
    run = SimulatedRun(mission, RunOptions(seed=3, camera="render"))
    ticks = [0]

    def stop_when_trailing(decision: object, _: object) -> None:
        ticks[0] += 1
        if run.engine.phase == "trail" or ticks[0] >= 60:
            raise KeyboardInterrupt  # ends the run cleanly, as Ctrl-C does

    run.on_tick = stop_when_trailing
    result = run.run()
    assert result.interrupted
    assert run.engine.phase == "trail", [(c.source, c.dest) for c in result.changes]
    assert result.faults == {}
    focus = run.engine.focus
    assert focus is not None
    track = run.tracker.tracks[focus]
    assert track.identified  # by its marker, read off the rendered pixels
    truth = run.world.vehicle(focus)
    assert track.x_m is not None
    assert track.y_m is not None
    assert math.hypot(track.x_m - truth.x_m, track.y_m - truth.y_m) < 1.0
    for name, other in run.tracker.tracks.items():  # nothing seen that is not there
        if other.seen and other.x_m is not None and other.y_m is not None:
            v = run.world.vehicle(name)
            assert math.hypot(other.x_m - v.x_m, other.y_m - v.y_m) < 2.0


class _Failing:
    """A localizer that raises on every call: a sensor failure, not a crash of the run."""

    calls = 0

    def locate(self, detections: object, pose: object, camera: object) -> list[object]:
        _Failing.calls += 1
        raise RuntimeError("lens cap on")


def test_a_localizer_that_always_fails_is_counted_and_the_run_goes_on() -> None:
    mission = load(ROOT / "missions" / "alligatr.yaml")
    run = SimulatedRun(mission, RunOptions(seed=3))
    pipeline = run.pipelines["secondary"]
    pipeline.localizers = (("aruco_scale", _Failing()),)
    pipeline._accepts = (None,)
    faults: list[str] = []
    run.on_fault = faults.append
    ticks = [0]

    def stop(decision: object, _: object) -> None:
        ticks[0] += 1
        if ticks[0] >= 120:
            raise KeyboardInterrupt

    run.on_tick = stop
    result = run.run()
    assert _Failing.calls > 0
    assert result.faults["aruco_scale"] == len(faults) == _Failing.calls
    assert all(line.startswith("aruco_scale.locate: RuntimeError: lens cap on") for line in faults)
    # the primary camera alone still finds and trails a vehicle
    assert any(c.dest == "trail" for c in result.changes)
