"""missions/expanding_square.yaml: it validates cleanly and flies, and a lost target is found.

The scripted runs fly the whole mission in the simulated world (the mock vehicle, the
detections camera, the real localizers, tracker and engine) with both ground vehicles
scripted: rgv_a drives slowly east until, 5 s after the drone starts trailing it, it leaves
the cameras' view.
"""

from __future__ import annotations

import itertools
import math
import random
from pathlib import Path
from typing import Any

import pytest

from alligatr.api import Setpoint
from alligatr.engine.core import FENCE_MARGIN_M, FENCE_VERTICAL_MARGIN_M, Change, Decision
from alligatr.engine.runner import RunOptions, RunResult, SimulatedRun
from alligatr.mission.model import Mission
from alligatr.safety import clamp
from alligatr.sim.world import GroundVehicle, World
from alligatr.validation import load, validate_path

MISSION_PATH = Path(__file__).parents[3] / "missions" / "expanding_square.yaml"
RGV_B = (38.0, 38.0)


class LostTarget:
    """A scripted world in which the focus is lost during trail, and what the run did.

    rgv_a starts at (8, 12) and drives east at 0.3 m/s (so trail does not turn to coarse);
    5 s after the drone first trails it, it jumps by ``jump`` and stands still there, or, with
    ``hide_s``, goes out of every camera's reach for that long and then comes back, standing
    still where it left. rgv_b stands still at ``RGV_B``.
    """

    def __init__(self, *, jump: tuple[float, float] = (0.0, 0.0), hide_s: float = 0.0) -> None:
        self.jump, self.hide_s = jump, hide_s
        self.lost_at_s = math.inf
        # Each tick in reacquire: the setpoint, the waypoint flown to, the datum, the drone.
        self.reacquire: list[tuple[Setpoint, tuple[float, float], Any, tuple[float, float]]] = []

    def rgv_a(self, t: float) -> tuple[float, float, float]:
        def driving(t: float) -> tuple[float, float]:
            return (min(8.0 + 0.3 * t, 40.0), 12.0)

        if t < self.lost_at_s:
            return (*driving(t), 0.0)
        x, y = driving(self.lost_at_s)
        if t < self.lost_at_s + self.hide_s:
            return (500.0, 500.0, 0.0)  # far out of the field, out of every camera's view
        return (x + self.jump[0], y + self.jump[1], 0.0)

    def world(self, mission: Mission, rng: random.Random) -> World:
        f = mission.field
        vehicles = [GroundVehicle("rgv_a", 1, 8.0, 12.0), GroundVehicle("rgv_b", 2, *RGV_B)]
        return World(f.width_m, f.length_m, vehicles, rng,
                     scripted={"rgv_a": self.rgv_a, "rgv_b": lambda t: (*RGV_B, 0.0)})

    def on_change(self, change: Change, run: SimulatedRun) -> None:
        if change.dest == "trail" and self.lost_at_s == math.inf:
            self.lost_at_s = change.time_s + 5.0

    def on_tick(self, decision: Decision, run: SimulatedRun) -> None:
        if decision.phase != "reacquire" or decision.setpoint is None:
            return
        motion = run.engine.motions["reacquire"]
        state = run.vehicle.state()
        self.reacquire.append((decision.setpoint, motion.waypoints[motion.waypoint_index],
                               motion.datum, (state.x_m, state.y_m)))

    def run(self) -> tuple[RunResult, Mission]:
        mission = load(MISSION_PATH)
        result = SimulatedRun(mission, RunOptions(seed=0, world=self.world),
                              on_change=self.on_change, on_tick=self.on_tick).run()
        return result, mission


def after(result: RunResult, source: str, dest: str) -> tuple[Change, Change]:
    """The first change from ``source`` to ``dest``, and the change that follows it."""
    changes = list(result.changes)
    i = next(i for i, c in enumerate(changes) if (c.source, c.dest) == (source, dest))
    return changes[i], changes[i + 1]


def test_the_mission_validates_with_no_diagnostics() -> None:
    result = validate_path(MISSION_PATH)
    assert result.diagnostics == []
    assert result.mission is not None
    reacquire = result.mission.phases["reacquire"]
    assert reacquire.motion.name == "expanding_square"
    into = {t.source for p in result.mission.phases.values() for t in p.transitions
            if t.dest == "reacquire"}
    assert into == {"trail", "coarse", "fine"}


def test_the_mission_flies_to_completion_in_the_simulated_world() -> None:
    result = SimulatedRun(load(MISSION_PATH), RunOptions(seed=0)).run()
    assert result.success, result.reason
    assert result.final_phase == "complete"


def test_a_target_that_moved_while_lost_is_found_by_the_square_and_trailed_again() -> None:
    scene = LostTarget(jump=(14.0, 0.0))  # beyond the trail's footprint, 6 m to either side
    result, _ = scene.run()

    lost, found = after(result, "trail", "reacquire")
    assert (lost.reason, lost.focus) == ("focus.lost", "rgv_a")
    assert (found.source, found.dest, found.reason, found.focus) == (
        "reacquire", "trail", "focus.in_view", "rgv_a")
    # The square was centred on the last estimate: where rgv_a was when it went.
    datum = scene.reacquire[0][2]
    truth = scene.rgv_a(scene.lost_at_s - 1e-6)
    assert math.dist(datum, truth[:2]) < 1.0
    assert result.success, result.reason


def test_a_target_gone_from_view_gets_the_whole_square_then_the_search() -> None:
    scene = LostTarget(hide_s=70.0)
    result, mission = scene.run()

    lost, gave_up = after(result, "trail", "reacquire")
    assert (gave_up.source, gave_up.dest) == ("reacquire", "search")
    assert gave_up.reason.startswith("phase.elapsed > 60 s")
    assert gave_up.time_s - lost.time_s == pytest.approx(60.0, abs=1.5)
    # Every setpoint was the waypoint being flown to, clamped by the engine; the drone went
    # round the square corner by corner (most corners lie beyond this small field) and
    # stayed inside the field.
    flown = []
    for setpoint, waypoint, _, drone in scene.reacquire:
        expected = clamp(Setpoint(*waypoint, setpoint.z_m), mission.field,
                         margin_m=FENCE_MARGIN_M, vertical_margin_m=FENCE_VERTICAL_MARGIN_M)
        assert (setpoint.x_m, setpoint.y_m) == pytest.approx((expected.x_m, expected.y_m))
        assert setpoint.z_m == pytest.approx(40 * 0.3048)
        assert mission.field.contains(*drone)
        if not flown or flown[-1] != waypoint:
            flown.append(waypoint)
    datum = scene.reacquire[0][2]
    corners = flown[1:] if flown[0] == datum else flown  # the drone was over the datum
    assert len(corners) >= 6
    # The track spacing: the primary camera's footprint at 40 ft (102 deg wide), less 20 %.
    spacing = 2 * 40 * 0.3048 * math.tan(math.radians(51)) * 0.8
    legs = [math.dist(a, b) for a, b in itertools.pairwise([datum, *corners])]
    assert legs[:6] == pytest.approx([spacing * k for k in (1, 1, 2, 2, 3, 3)])
    assert result.success, result.reason
