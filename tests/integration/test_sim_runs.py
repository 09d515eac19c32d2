"""Runs end to end: on rendered frames, with a plugin that fails on every call, with slow ones."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from alligatr.api import Detection, MotionContext, Setpoint
from alligatr.clock import ManualClock
from alligatr.errors import Interrupted
from alligatr.motions import Lawnmower
from alligatr.perception.localizers import ArucoScaleLocalizer
from alligatr.report import format_summary
from alligatr.run import Callbacks, Overruns, Run, RunOptions, RunResult
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]


def test_rendered_frames_find_a_vehicle_by_its_marker_and_trail_it() -> None:
    # Seed 1 trails its first vehicle about 12 s in. Every frame of both cameras is drawn at
    # 1280 x 720 and goes through the mission's own detectors ([aruco, blob] and aruco). At
    # that size a marker seen from 45 ft is 11 px wide in the primary camera, at the edge of
    # what aruco reads, so the run goes on until the focus's marker is read (or 60 ticks).
    mission = load(ROOT / "missions" / "alligatr.yaml")
    ticks = [0]

    def stop_when_trailing(decision: object, run: Run) -> None:
        ticks[0] += 1
        focus = run.engine.focus
        identified = focus is not None and run.tracker.tracks[focus].identified
        if (run.engine.phase == "trail" and identified) or ticks[0] >= 60:
            raise KeyboardInterrupt  # ends the run cleanly, as Ctrl-C does

    run = Run(mission, RunOptions(seed=1, camera="render"),
              observers=[Callbacks(on_tick=stop_when_trailing)])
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
    faults: list[str] = []
    ticks = [0]

    def stop(decision: object, _: object) -> None:
        ticks[0] += 1
        if ticks[0] >= 120:
            raise KeyboardInterrupt

    run = Run(mission, RunOptions(seed=3),
              observers=[Callbacks(on_fault=faults.append, on_tick=stop)])
    pipeline = run.pipelines["secondary"]
    pipeline.localizers = (("aruco_scale", _Failing()),)
    pipeline._accepts = (None,)
    result = run.run()
    assert _Failing.calls > 0
    assert result.faults["aruco_scale"] == len(faults) == _Failing.calls
    assert all(line.startswith("aruco_scale.locate: RuntimeError: lens cap on") for line in faults)
    # the primary camera alone still finds and trails a vehicle
    assert any(c.dest == "trail" for c in result.changes)


# -- plugin calls that overrun their budget (issue 13) ------------------------------------------


class _Slowed:
    """The real aruco_scale localizer, each call moving the run's plugin clock on ``took_s``."""

    def __init__(self, clock: ManualClock, took_s: float) -> None:
        self.inner = ArucoScaleLocalizer({"marker_size": 0.3})
        self.clock, self.took_s, self.calls = clock, took_s, 0

    def accepts(self, detection: Detection) -> bool:
        return self.inner.accepts(detection)

    def locate(self, detections: object, pose: object, camera: object) -> list[object]:
        self.calls += 1
        self.clock.advance(self.took_s)
        return self.inner.locate(detections, pose, camera)


def _slowed_run(took_s: float, ticks: int) -> tuple[Run, RunResult, list[str], _Slowed]:
    clock = ManualClock()
    told: list[str] = []
    count = [0]

    def stop(decision: object, _: object) -> None:
        count[0] += 1
        if count[0] >= ticks:
            raise KeyboardInterrupt

    run = Run(load(ROOT / "missions" / "alligatr.yaml"), RunOptions(seed=3),
              observers=[Callbacks(on_fault=told.append, on_tick=stop)], plugin_clock=clock.now)
    slowed = _Slowed(clock, took_s)
    pipeline = run.pipelines["secondary"]
    pipeline.localizers = (("aruco_scale", slowed),)
    pipeline._accepts = (slowed.accepts,)
    return run, run.run(), told, slowed


def test_a_localizer_that_overruns_every_call_is_counted_told_once_then_every_10_s() -> None:
    run, result, told, slowed = _slowed_run(0.75, 120)  # 0.75 s a call against 0.5 s; 60 s
    assert slowed.calls > 20
    assert result.faults == {"aruco_scale": slowed.calls}
    assert result.overruns == {"aruco_scale": Overruns(slowed.calls, 0.75, "locate", 0.5)}
    assert told[0] == "aruco_scale.locate: took 0.75 s, over its 0.5 s budget"
    counted = [re.fullmatch(r"aruco_scale\.locate: took 0\.75 s, over its 0\.5 s budget "
                            r"\((\d+) more since the last, the longest 0\.75 s\)", line)
               for line in told[1:]]
    assert all(counted), told
    assert 1 <= len(counted) <= 6  # at most every 10 s of the run's 60
    # the first, each count and its own told line: every overrun, once
    assert 1 + sum(int(m.group(1)) + 1 for m in counted if m) <= slowed.calls
    n = slowed.calls
    assert (f"faults: aruco_scale x{n} ({n} over the 0.5 s budget; the longest: locate ran "
            "0.75 s)") in format_summary(result, run).splitlines()


def test_an_overrun_changes_nothing_but_the_faults() -> None:
    # Timing plugin calls reads a clock: what the run does must not depend on it.
    _, quick, quick_told, _ = _slowed_run(0.0, 120)
    _, slow, _, _ = _slowed_run(10.0, 120)
    assert quick.faults == {}
    assert quick_told == []
    assert slow.overruns["aruco_scale"].longest_s == 10.0
    assert slow.changes == quick.changes
    assert slow.targets == quick.targets
    assert (slow.reason, slow.duration_s) == (quick.reason, quick.duration_s)


Step = Callable[[Lawnmower, MotionContext], Setpoint]


def _flown_with(monkeypatch: pytest.MonkeyPatch, step: Step, clock: ManualClock
                ) -> tuple[Run, RunResult, list[str]]:
    """The reference mission, search flying ``step``, its plugin calls timed on ``clock``."""
    monkeypatch.setattr(Lawnmower, "step", step)
    told: list[str] = []
    run = Run(load(ROOT / "missions" / "alligatr.yaml"), RunOptions(seed=0),
              observers=[Callbacks(on_fault=told.append)], plugin_clock=clock.now)
    return run, run.run(), told


def test_a_motion_step_that_overruns_is_a_fault_of_the_motion_and_the_mission_goes_on(
        monkeypatch: pytest.MonkeyPatch) -> None:
    clock = ManualClock()
    plain = Lawnmower.step
    stalled: list[float] = []

    def step(self: Lawnmower, ctx: MotionContext) -> Setpoint:
        if not stalled:  # its first step takes 10 s
            stalled.append(ctx.time_s)
            clock.advance(10.0)
        return plain(self, ctx)

    run, result, told = _flown_with(monkeypatch, step, clock)
    assert result.success, result.reason  # the mock has no watchdog: the mission flew on
    assert told == ["lawnmower.step: took 10.0 s, over its 0.5 s budget"]
    assert result.faults == {"lawnmower": 1}
    assert result.overruns == {"lawnmower": Overruns(1, 10.0, "step", 0.5)}
    assert format_summary(result, run).splitlines()[-1] == (
        "faults: lawnmower x1 (step ran 10.0 s, over the 0.5 s budget)")


def test_a_stall_the_operator_interrupts_is_counted_as_the_overrun_it_was(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # A step that never returns is ended by Ctrl-C: the 10 s it had run are its fault.
    clock = ManualClock()

    def step(self: Lawnmower, ctx: MotionContext) -> Setpoint:
        clock.advance(10.0)
        raise Interrupted("SIGINT")  # as alligatr's handler raises it, mid-call

    _, result, told = _flown_with(monkeypatch, step, clock)
    assert result.interrupted
    assert result.final_phase == "search"
    assert told == ["lawnmower.step: ran 10.0 s until the run was interrupted, over its 0.5 s "
                    "budget"]
    assert result.faults == {"lawnmower": 1}


def test_the_summary_gives_each_estimates_predicted_2drms_and_flags_one_over_its_need() -> None:
    from dataclasses import replace

    run = Run(load(ROOT / "missions" / "alligatr.yaml"), RunOptions(seed=0))
    result = run.run()
    plain = format_summary(result, run)
    assert "predicted 2DRMS" in plain.splitlines()[3]
    assert "UNCERTAIN" not in plain
    first = result.targets[0]
    x, y, claim = first.estimates["fine"]
    row = next(line for line in plain.splitlines() if line.startswith(first.name))
    predicted, errors = re.findall(r"\S+ / \S+ / \S+", row)  # beside the errors
    assert predicted.split(" / ")[1] == f"{claim:.2f}"
    assert errors.split(" / ")[1] == f"{first.errors_m['fine']:.2f}"
    # A fine estimate that claims 1.5 m is flagged, truth or none (a real flight has none).
    vague = replace(first, estimates={**first.estimates, "fine": (x, y, 1.5)},
                    errors_m={k: None for k in first.errors_m})
    flagged = format_summary(replace(result, targets=(vague, *result.targets[1:])), run)
    assert (f"UNCERTAIN: {first.name} fine: predicted 2DRMS 1.50 m, required 1 m (the data "
            "does not localize the target as required, by its own account)"
            ) in flagged.splitlines()
