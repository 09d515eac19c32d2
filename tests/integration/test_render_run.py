"""A run on rendered frames: the real detectors, localizers, tracker and engine together."""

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
