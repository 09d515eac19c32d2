"""The engine's parts: the phase vote, the phase machine, the tick's contract."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from alligatr.api import Setpoint, VehicleState
from alligatr.engine.core import Engine
from alligatr.engine.machine import MachineError, PhaseMachine, trigger_name
from alligatr.engine.vote import PhaseVote
from alligatr.registry import Registry
from alligatr.safety import FENCE_MARGIN_M
from alligatr.tracking import Tracker
from alligatr.validation import load

ROOT = Path(__file__).resolve().parents[2]
MISSION = load(ROOT / "missions" / "alligatr.yaml")
FT = 0.3048


def _engine() -> Engine:
    registry = Registry()
    motions = {name: registry.build(registry.find("motions", p.motion.name), p.motion.params)
               for name, p in MISSION.phases.items()}
    return Engine(MISSION, motions, Tracker(MISSION))


def _state(t: float, x: float = 10.0, y: float = 10.0, z: float = 40 * FT, **kw: object
           ) -> VehicleState:
    return VehicleState(t, x, y, z, armed=True, **kw)  # type: ignore[arg-type]


# --- the vote ---------------------------------------------------------------------------------


def test_a_transition_needs_the_majority_of_the_window() -> None:
    a, b = MISSION.phases["search"].transitions[:2]
    vote = PhaseVote(5, 3)
    assert [vote.propose(p) for p in (a, None, a)] == [None, None, None]
    assert vote.propose(a) is a  # 3 of the last 4
    vote.clear()
    # two false positives in a row never win; nor do alternating proposals
    assert [vote.propose(p) for p in (a, a, None, None, None, a, b, a, b)] == [None] * 9
    assert vote.propose(b) is b  # b has 3 of the last 5: a, b, a, b, b


def test_old_proposals_leave_the_window() -> None:
    a = MISSION.phases["search"].transitions[0]
    vote = PhaseVote(5, 3)
    for p in (a, a, None, None, None, None, None):
        assert vote.propose(p) is None
    assert vote.history == (None,) * 5
    assert vote.propose(a) is None


@pytest.mark.parametrize(("window", "majority"), [(5, 2), (4, 2), (3, 4), (0, 0)])
def test_a_vote_that_is_not_a_majority_is_refused(window: int, majority: int) -> None:
    with pytest.raises(ValueError, match="not a majority"):
        PhaseVote(window, majority)


# --- the machine ------------------------------------------------------------------------------


def test_the_machine_carries_out_declared_transitions_with_callbacks_in_order() -> None:
    calls: list[tuple[str, str, str]] = []
    machine = PhaseMachine(MISSION, lambda p, t: calls.append(("exit", p, t.dest)),
                           lambda p, t: calls.append(("enter", p, t.source)))
    assert machine.phase == "takeoff"
    [to_search] = MISSION.phases["takeoff"].transitions
    machine.fire(to_search)
    assert machine.phase == "search"
    assert calls == [("exit", "takeoff", "search"), ("enter", "search", "takeoff")]
    # a transition of another phase is refused, and nothing runs
    trail_to_coarse = MISSION.phases["trail"].transitions[0]
    with pytest.raises(MachineError):
        machine.fire(trail_to_coarse)
    assert machine.phase == "search"
    assert len(calls) == 2


def test_the_machine_fires_a_copy_of_a_transition_as_the_transition_itself() -> None:
    # Triggers are looked up by the mission's own objects; an equal copy takes the slow path.
    machine = PhaseMachine(MISSION, lambda p, t: None, lambda p, t: None)
    [to_search] = MISSION.phases["takeoff"].transitions
    copy = dataclasses.replace(to_search)
    assert copy is not to_search

    machine.fire(copy)

    assert machine.phase == "search"


def test_every_transition_has_its_own_trigger() -> None:
    names = [trigger_name(t) for p in MISSION.phases for t in MISSION.transitions_from(p)]
    assert len(names) == len(set(names)) == MISSION.transition_count


# --- the tick ---------------------------------------------------------------------------------


def test_takeoff_climbs_and_hands_over_to_search_when_in_band() -> None:
    engine = _engine()
    d = engine.tick(0.0, _state(0.0, *MISSION.field.home_m, z=0.0))
    assert d.phase == "takeoff"
    assert d.setpoint is not None
    assert d.setpoint.z_m >= MISSION.field.altitude_min_m  # climbs into the band
    # in band: the vote needs 3 ticks
    phases = [engine.tick(0.5 * k, _state(0.5 * k, z=35 * FT)).phase for k in range(1, 5)]
    assert phases == ["takeoff", "takeoff", "search", "search"]
    [change] = engine.changes
    assert (change.source, change.dest, change.reason) == ("takeoff", "search", "drone.in_band")


def test_the_boundary_rule_fires_on_the_same_tick_without_a_vote() -> None:
    engine = _engine()
    for k in range(3):
        engine.tick(0.5 * k, _state(0.5 * k))
    assert engine.phase == "search"
    d = engine.tick(1.5, _state(1.5, x=-3.0))
    assert d.phase == "boundary"
    assert d.changes[0].safety
    assert d.changes[0].reason == "boundary"


def test_a_pilot_in_another_mode_suspends_the_engine() -> None:
    engine = _engine()
    d = engine.tick(0.0, _state(0.0, mode="LOITER", guided=False))
    assert d.setpoint is None
    assert "LOITER" in d.suspended
    d = engine.tick(0.5, _state(0.0))  # telemetry half a second old: still fresh
    assert d.setpoint is not None
    d = engine.tick(3.0, _state(0.5))  # 2.5 s old: stale
    assert d.setpoint is None
    assert "old" in d.suspended
    assert engine.tick(3.5, None).setpoint is None


class _Broken:
    def __init__(self, result: object) -> None:
        self.result = result
        self.started = 0

    def start(self, ctx: object) -> None:
        self.started += 1

    def step(self, ctx: object) -> object:
        if isinstance(self.result, BaseException):
            raise self.result
        return self.result

    def stop(self) -> None:
        pass


@pytest.mark.parametrize("result", [RuntimeError("boom"), Setpoint(math.nan, 1.0, 10.0),
                                    "north", None, Setpoint(1.0, 2.0, math.inf),
                                    Setpoint(True, False, True),  # type: ignore[arg-type]
                                    Setpoint(1.0, 2.0, "10")])  # type: ignore[arg-type]
def test_a_failing_motion_primitive_is_a_fault_and_the_drone_holds(result: object) -> None:
    engine = _engine()
    low = 3.0  # below the band: takeoff goes on climbing
    first = engine.tick(0.0, _state(0.0, x=20.0, y=20.0, z=low))
    assert first.setpoint is not None
    engine.motions["takeoff"] = _Broken(result)
    engine._started_motion = False
    d = engine.tick(0.5, _state(0.5, x=21.0, y=20.0, z=low))
    assert d.setpoint == first.setpoint  # the last safe setpoint, held
    assert d.faults
    assert engine.faults["climb"] == 1
    engine.tick(1.0, _state(1.0, z=low))
    assert engine.faults["climb"] == 2  # and it goes on, counting


def test_setpoints_stay_a_margin_inside_the_fence() -> None:
    engine = _engine()
    for k in range(3):
        engine.tick(0.5 * k, _state(0.5 * k))
    engine.motions["search"] = _Broken(Setpoint(-50.0, 500.0, 1000.0))
    engine._started_motion = False
    d = engine.tick(1.5, _state(1.5))
    f = MISSION.field
    assert d.setpoint is not None
    assert (d.setpoint.x_m, d.setpoint.y_m) == (FENCE_MARGIN_M, f.length_m - FENCE_MARGIN_M)
    assert f.altitude_min_m < d.setpoint.z_m < f.altitude_max_m


def test_the_engine_keeps_its_promise_of_fresh_snapshots() -> None:
    # The tick decides without staleness checks: sound only while every bound in the catalogue
    # is at least the telemetry bound the engine suspends itself at, and every value it puts
    # in a snapshot is stamped.
    from alligatr.engine.core import TELEMETRY_STALE_S
    from alligatr.mission.signals import catalogue

    assert all(s.stale_after_s >= TELEMETRY_STALE_S for s in catalogue()
               if s.stale_after_s is not None)
    engine = _engine()
    engine.tick(0.0, _state(0.0))
    snap = engine.snapshot(0.6, _state(0.0, battery=0.8))
    unstamped = {k for k in snap.values if k not in snap.stamps}
    assert unstamped == {"phase.elapsed", "mission.elapsed"}  # the two that never go stale
    assert max(0.6 - t for t in snap.stamps.values()) <= TELEMETRY_STALE_S


def test_after_a_suspension_the_vote_starts_again() -> None:
    engine = _engine()
    engine.tick(0.0, _state(0.0, *MISSION.field.home_m, z=0.0))
    for k in (1, 2):  # two of the three proposals the vote needs
        engine.tick(0.5 * k, _state(0.5 * k, z=35 * FT))
    assert engine.tick(1.5, _state(1.5, z=35 * FT, mode="LOITER", guided=False)).suspended
    phases = [engine.tick(2.0 + 0.5 * k, _state(2.0 + 0.5 * k, z=35 * FT)).phase
              for k in range(3)]
    assert phases == ["takeoff", "takeoff", "search"]  # three new proposals, not one


def test_a_hover_holds_one_setpoint_and_sends_nothing_when_the_pilot_has_it() -> None:
    engine = _engine()
    for k in range(3):
        engine.tick(0.5 * k, _state(0.5 * k))
    hold = engine.hover(_state(1.5, x=20.0, y=21.0, z=12.0, yaw_rad=0.3))
    assert (hold.x_m, hold.y_m, hold.z_m, hold.yaw_rad) == (20.0, 21.0, 12.0, 0.3)
    for k in range(4, 10):  # it moves on: the hold stays where it was asked
        d = engine.tick(0.5 * k, _state(0.5 * k, x=30.0, y=-5.0))
        assert d.setpoint == hold
        assert d.suspended.startswith("hovering")
        assert d.changes == ()
    d = engine.tick(5.0, _state(5.0, mode="LOITER", guided=False))
    assert d.setpoint is None
    assert "LOITER" in d.suspended
    assert engine.resume()
    assert not engine.resume()
    assert engine.tick(5.5, _state(5.5)).setpoint != hold


def test_the_summary_counts_each_kind_of_suspension_apart() -> None:
    from alligatr.engine.core import suspension
    from alligatr.report import _suspended

    engine = _engine()
    now = 100.0
    kinds = [suspension(engine.suspended(now, state)) for state in (
        None, _state(now - 5.0), _state(now, guided=False, mode="LOITER"))]
    assert kinds == ["no telemetry", "no telemetry", "with the pilot"]
    assert suspension("hovering: the operator paused the mission") == "hovering"
    assert engine.suspended(now, _state(now)) == ""
    assert _suspended({"no telemetry": 428.04, "with the pilot": 12.0, "hovering": 0.01}) == (
        " (of it 428.0 s with no telemetry, 12.0 s with the pilot)")
    assert _suspended({}) == ""
