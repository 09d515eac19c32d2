"""The run loop over its declared parts: observers, capabilities, and nothing hard-coded."""

from __future__ import annotations

import ast
import io
from pathlib import Path
from typing import Any

import pytest
from scenario.harness import MISSION_PATH

from alligatr.api import (
    GroundLink,
    Launchable,
    Observation,
    Operated,
    RunObserver,
    Setpoint,
    Sighting,
    SimulatedVehicle,
)
from alligatr.engine.core import Change, Decision
from alligatr.operator import Request
from alligatr.registry import PluginInfo, Registry
from alligatr.report import RunPrinter
from alligatr.run import Run, RunOptions, RunResult
from alligatr.run.clocks import SteppedClock
from alligatr.validation import load
from alligatr.vehicles.mock import MockVehicle

MISSION = load(MISSION_PATH)
LOOP = Path(__file__).parents[2] / "alligatr" / "run" / "loop.py"


class Everything(RunObserver):
    """Counts what each hook was told, in order."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.frames: list[Sighting] = []
        self.observations = 0
        self.setpoints: list[Setpoint] = []
        self.changes: list[Change] = []
        self.ticks: list[Decision] = []
        self.result: RunResult | None = None

    def on_start(self, run: Any) -> None:
        self.calls.append("start")

    def on_frame(self, sighting: Sighting) -> None:
        self.frames.append(sighting)

    def on_observations(self, observations: Any, run: Any) -> None:
        self.observations += len(observations)
        assert all(isinstance(o, Observation) for o in observations)

    def on_tick(self, decision: Decision, run: Any) -> None:
        self.ticks.append(decision)

    def on_change(self, change: Change, run: Any) -> None:
        self.changes.append(change)

    def on_setpoint(self, setpoint: Setpoint) -> None:
        self.setpoints.append(setpoint)

    def on_end(self, result: RunResult, run: Any) -> None:
        self.calls.append("end")
        self.result = result


def test_observers_hear_every_frame_tick_change_and_setpoint_of_a_run() -> None:
    seen = Everything()
    run = Run(MISSION, RunOptions(seed=1), observers=[seen])
    result = run.run()
    assert result.success, result.reason
    assert seen.calls == ["start", "end"]
    assert seen.result is result
    assert [c.dest for c in seen.changes] == [c.dest for c in result.changes]
    ticks = round(result.duration_s * MISSION.planner.rate_hz) + 1
    assert len(seen.ticks) == ticks
    frames = sum(round(result.duration_s * s.rate_hz) + 1 for s in MISSION.sensors.values())
    assert len(seen.frames) == frames
    assert {f.sensor for f in seen.frames} == set(MISSION.sensors)
    # every observation the tracker gathered was told to the observers first
    gathered = sum(len(obs) for t in run.tracker.tracks.values() for obs in t.collected.values())
    assert seen.observations >= gathered > 0
    assert len(seen.setpoints) == sum(1 for d in seen.ticks if d.setpoint is not None)


def test_a_printer_on_a_terminal_does_not_change_the_run() -> None:
    # The status line shows the drone's altitude at every other tick; read from the vehicle,
    # it drew the mock's attitude noise again, and a run on a terminal was not the seed's.
    quiet = Run(MISSION, RunOptions(seed=3)).run()
    terminal = io.StringIO()
    shown = Run(MISSION, RunOptions(seed=3),
                observers=[RunPrinter(terminal, status=True)]).run()
    assert "alt" in terminal.getvalue()
    assert shown.changes == quiet.changes
    assert shown.targets == quiet.targets


class Plain(MockVehicle):
    """A simulated vehicle with none of the optional capabilities: no operator, no ground."""

    abort = release = resume = None  # type: ignore[assignment]


class _Plugins(Registry):
    def __init__(self, vehicle: type) -> None:
        super().__init__()
        self._vehicle = vehicle

    def load(self, info: PluginInfo) -> type:
        return self._vehicle if info.kind == "vehicles" else super().load(info)


def test_a_vehicle_without_the_operator_capability_refuses_abort_and_flies_on() -> None:
    assert not isinstance(Plain({}), Operated)
    run = Run(MISSION, RunOptions(seed=1), _Plugins(Plain))
    replies: list[tuple[bool, str]] = []
    run.inbox.put(Request("abort", "terminal", lambda ok, why: replies.append((ok, why))))
    result = run.run()
    assert replies == [(False, "this vehicle cannot")]
    assert result.success
    assert not result.aborted


def test_the_mock_declares_its_capabilities_and_the_run_steps_it() -> None:
    mock = MockVehicle({})
    assert isinstance(mock, SimulatedVehicle)
    assert isinstance(mock, Operated)
    assert not isinstance(mock, Launchable)
    assert not isinstance(mock, GroundLink)
    run = Run(MISSION, RunOptions(seed=1))
    assert isinstance(run.clock, SteppedClock)
    assert run.clock.pace == "as fast as possible"


@pytest.mark.parametrize("speed", [None, 1e6])
def test_pacing_only_waits(speed: float | None) -> None:
    # A paced run is the seed's run, whatever the pace.
    base = Run(MISSION, RunOptions(seed=2)).run()
    paced = Run(MISSION, RunOptions(seed=2, speed=speed)).run()
    assert paced.changes == base.changes
    assert paced.targets == base.targets


def test_the_loop_names_no_plugin_no_camera_mode_and_asks_no_vehicle_what_it_is() -> None:
    tree = ast.parse(LOOP.read_text())
    docstrings = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)}
    words = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
             and isinstance(n.value, str) and id(n) not in docstrings}
    named = {"mock", "mavlink", "aruco", "blob", "aruco_scale", "pinhole", "detections",
             "render", "capture"} & {w.strip("'\"") for text in words for w in text.split()}
    assert named == set()
    capabilities = {"SimulatedVehicle", "Launchable", "Operated", "GroundLink"}
    probes = [ast.unparse(n) for n in ast.walk(tree) if isinstance(n, ast.Call)
              and isinstance(n.func, ast.Name)
              and (n.func.id in {"getattr", "hasattr"} or (n.func.id == "isinstance"
                   and capabilities & {ast.unparse(a) for a in n.args}))]
    assert probes == []


def test_every_tick_with_observations_has_its_ground_truth_even_when_interrupted() -> None:
    class StopAtFirstChange(RunObserver):
        ticks = 0

        def on_observations(self, observations: Any, run: Any) -> None:
            self.ticks += 1

        def on_change(self, change: Change, run: Any) -> None:
            raise KeyboardInterrupt  # in the middle of a tick, after its observations

    stop = StopAtFirstChange()
    run = Run(MISSION, RunOptions(seed=1), observers=[stop])
    result = run.run()
    assert result.interrupted
    assert run.truth is not None
    assert {len(path) for path in run.truth.paths.values()} == {stop.ticks}
