"""The rules over every phase: the boundary, the time limit, the phase vote, suspension."""

from __future__ import annotations

import math

import pytest
from scenario.harness import Drive, no_changes, only_change

from alligatr.api import VehicleState
from alligatr.mission.model import Mission
from alligatr.registry import Registry

A_XY = (20.0, 20.0)
IN_VIEW = "next_target.in_view and not next_target.coarse_done"
#: The phases the boundary rule applies to: all but takeoff, boundary and the final one.
GUARDED = ("search", "trail", "coarse", "fine", "joint")


def outside(mission: Mission) -> dict[str, dict[str, float]]:
    """States just out of the field or the band, each otherwise in bounds."""
    f = mission.field
    return {
        "west": {"x_m": -0.5},
        "north": {"y_m": f.length_m + 0.5},
        "above": {"z_m": f.altitude_max_m + 0.5},
        "below": {"z_m": f.altitude_min_m - 0.5},
        "far": {"x_m": 1e6, "y_m": -1e6},
    }


# -- the boundary -------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["west", "north", "above", "below", "far"])
@pytest.mark.parametrize("phase", GUARDED)
def test_out_of_bounds_goes_to_boundary_on_the_same_tick(drive: Drive, mission: Mission,
                                                         phase: str, where: str) -> None:
    drive.force(phase, "rgv_a")
    assert no_changes(drive.ticks(3))
    assert drive.phase == phase
    history = drive.engine.vote.history
    assert all(p is None for p in history)  # nothing was proposed, so nothing is voted on
    d = drive.tick(drive.state(**outside(mission)[where]))
    assert only_change(d) == (phase, "boundary", "boundary")
    assert d.changes[0].safety
    assert d.phase == "boundary"
    assert drive.engine.vote.history == ()


@pytest.mark.parametrize("phase", ["takeoff", "boundary", "complete"])
def test_the_boundary_rule_does_not_apply_to(drive: Drive, mission: Mission,
                                             phase: str) -> None:
    drive.force(phase)
    drive.drone = (-5.0, 10.0, 0.0)  # out of the field and under the band
    for d in drive.ticks(8):
        assert d.setpoint is not None
        assert d.phase == phase
        assert not d.changes


def test_boundary_holds_until_back_in_bounds_then_searches(drive: Drive,
                                                           mission: Mission) -> None:
    drive.force("search")
    drive.drone = (-5.0, 10.0, 12.0)
    d = drive.tick()
    assert only_change(d) == ("search", "boundary", "boundary")
    for _ in range(10):
        d = drive.tick()
        assert d.phase == "boundary"
        assert not d.changes
        # goto_center: the field's centre, at 45 ft.
        assert d.setpoint is not None
        assert not d.setpoint.transit
        assert (d.setpoint.x_m, d.setpoint.y_m) == pytest.approx(mission.field.center_m)
        assert d.setpoint.z_m == pytest.approx(45 * 0.3048)
    drive.drone = (1.0, 10.0, 12.0)
    first, second, third = drive.ticks(3)
    assert first.phase == second.phase == "boundary"
    assert only_change(third) == ("boundary", "search", "drone.in_bounds")
    assert not third.changes[0].safety


def test_boundary_beats_the_phases_own_transitions(drive: Drive, mission: Mission) -> None:
    """A target in view for the vote's two ticks, then out of bounds: boundary, not trail."""
    drive.force("search")
    drive.visible["rgv_a"] = A_XY
    assert no_changes(drive.ticks(2))
    d = drive.tick(drive.state(z_m=mission.field.altitude_max_m + 1.0))
    assert only_change(d) == ("search", "boundary", "boundary")


# -- the time limit -----------------------------------------------------------------------


def _keep(mission: Mission, phase: str) -> dict[str, float]:
    """A state that keeps ``phase`` where it is (no target is ever seen)."""
    hx, hy = mission.field.home_m
    if phase == "takeoff":
        return {"x_m": hx, "y_m": hy, "z_m": 0.0}
    if phase == "boundary":
        return {"x_m": -5.0}
    return {}


@pytest.mark.parametrize("phase", ["takeoff", "boundary", *GUARDED])
def test_the_time_limit_ends_any_phase_at_once(mission: Mission, registry: Registry,
                                               phase: str) -> None:
    start = 100.0  # the mission's clock starts at the first tick, not at 0
    drive = Drive(mission, registry, start=start)
    drive.force(phase, "rgv_a")
    keep = _keep(mission, phase)
    limit = mission.mission_time_s
    assert limit == pytest.approx(8 * 60.0)
    for t in (start, start + 60.0, start + limit - 60.0, start + limit - drive.dt):
        d = drive.tick(drive.state(time_s=t, **keep), at=t)
        assert d.phase == phase, t
        assert not d.changes, t
    t = start + limit
    d = drive.tick(drive.state(time_s=t, **keep), at=t)
    assert only_change(d) == (phase, "complete", "time_limit")
    assert d.changes[0].safety
    assert drive.engine.finished
    assert drive.engine.mission_elapsed_s == pytest.approx(limit)


def test_the_time_limit_comes_before_the_boundary(drive: Drive) -> None:
    drive.force("search")
    drive.tick()
    t = drive.now + drive.mission.mission_time_s
    d = drive.tick(drive.state(time_s=t, x_m=-10.0), at=t)
    assert only_change(d) == ("search", "complete", "time_limit")


def test_the_time_limit_at_2_hz_all_the_way(drive: Drive) -> None:
    """Ticked every 0.5 s from takeoff, a mission stuck in search ends on the 961st tick."""
    drive.force("search")
    decisions = drive.ticks(round(drive.mission.mission_time_s / drive.dt))
    assert no_changes(decisions)
    d = drive.tick()
    assert d.time_s == drive.mission.mission_time_s
    assert only_change(d) == ("search", "complete", "time_limit")


# -- the phase vote -----------------------------------------------------------------------


def _search_with_a_flicker(drive: Drive, pattern: str) -> list[str]:
    """In search, rgv_a in view on the ticks marked ``T`` of ``pattern``; the phases after."""
    drive.force("search")
    phases = []
    for mark in pattern:
        if mark == "T":
            drive.visible["rgv_a"] = A_XY
        else:
            drive.visible.pop("rgv_a", None)
        phases.append(drive.tick().phase)
    return phases


@pytest.mark.parametrize("pattern", ["T", "TT", "TTFFFFFF", "TFTFFFTFFF", "TTFFFT", "TTFFFTT"])
def test_a_guard_true_on_fewer_than_3_of_5_ticks_changes_nothing(drive: Drive,
                                                                 pattern: str) -> None:
    assert _search_with_a_flicker(drive, pattern) == ["search"] * len(pattern)


@pytest.mark.parametrize(("pattern", "changes_on"), [
    ("TTT", 2), ("TTFT", 3), ("TFTFT", 4), ("FFTTFFT", 6), ("TTFFFTTT", 7)])
def test_a_guard_true_on_3_of_the_last_5_ticks_wins(drive: Drive, pattern: str,
                                                    changes_on: int) -> None:
    phases = _search_with_a_flicker(drive, pattern)
    assert phases == ["search"] * changes_on + ["trail"] * (len(pattern) - changes_on)
    assert only_change(drive.decisions[changes_on]) == ("search", "trail", IN_VIEW)


def test_the_vote_history_is_cleared_on_a_phase_change(drive: Drive) -> None:
    drive.force("search")
    drive.visible["rgv_a"] = A_XY
    drive.ticks(2)
    assert len(drive.engine.vote.history) == 2
    d = drive.tick()
    assert d.phase == "trail"
    assert drive.engine.vote.history == ()
    # Out of bounds (at once), back in bounds (three ticks), and search again: rgv_a is
    # still in view, and search's old proposals must not count, so it takes three more.
    d = drive.tick(drive.state(x_m=-1.0))
    assert d.phase == "boundary"
    assert drive.engine.vote.history == ()
    assert [d.phase for d in drive.ticks(3)] == ["boundary", "boundary", "search"]
    assert drive.engine.vote.history == ()
    assert [d.phase for d in drive.ticks(3)] == ["search", "search", "trail"]


def test_a_safety_rule_is_not_voted_and_leaves_no_vote(drive: Drive) -> None:
    """One tick out of bounds is enough; once back, boundary's own vote starts empty."""
    drive.force("search")
    d = drive.tick(drive.state(y_m=-0.1))
    assert d.phase == "boundary"
    d = drive.tick()
    assert d.phase == "boundary"
    assert len(drive.engine.vote.history) == 1


# -- suspension ---------------------------------------------------------------------------


def _suspending(drive: Drive, why: str, t: float | None = None) -> VehicleState | None:
    """A state the engine must not act on, for a tick at ``t`` (the next one by default)."""
    t = drive.next_time if t is None else t
    if why == "not guided":
        return drive.state(time_s=t, guided=False, mode="LOITER")
    if why == "stale":
        return drive.state(time_s=t - 1.01)
    return None


@pytest.mark.parametrize("why", ["not guided", "stale", "none"])
def test_suspended_no_setpoint_and_no_transition(drive: Drive, mission: Mission,
                                                 why: str) -> None:
    # In takeoff, in the band: the guard is true on every one of these ticks.
    drive.drone = (*mission.field.home_m, 10.0)
    for _ in range(6):
        d = drive.tick(_suspending(drive, why))
        assert d.setpoint is None
        assert d.suspended
        assert not d.changes
        assert d.phase == "takeoff"
    assert drive.engine.vote.history == ()  # suspended ticks propose nothing
    # Resumed: the guard needs its three ticks.
    assert [d.phase for d in drive.ticks(3)] == ["takeoff", "takeoff", "search"]
    assert all(d.setpoint is not None for d in drive.decisions[-3:])


@pytest.mark.parametrize("why", ["not guided", "stale", "none"])
def test_suspended_the_safety_rules_do_not_fire_either(drive: Drive, why: str) -> None:
    drive.force("search")
    drive.tick()
    drive.drone = (-20.0, -20.0, 40.0)  # far out: the pilot has it
    for _ in range(4):
        d = drive.tick(_suspending(drive, why))
        assert d.phase == "search"
        assert d.setpoint is None
        assert not d.changes
    t = drive.now + drive.mission.mission_time_s  # past the time limit
    d = drive.tick(_suspending(drive, why, t), at=t)
    assert d.phase == "search"
    assert d.setpoint is None
    assert not d.changes


def test_suspension_reasons(drive: Drive) -> None:
    assert drive.tick(None).suspended == "no telemetry yet"
    assert "LOITER" in drive.tick(drive.state(guided=False, mode="LOITER")).suspended
    t = drive.next_time
    assert "1.5 s old" in drive.tick(drive.state(time_s=t - 1.5)).suspended


def test_telemetry_exactly_1_s_old_is_still_fresh(drive: Drive) -> None:
    drive.force("search")
    d = drive.tick(drive.state(time_s=drive.next_time - 1.0))
    assert d.setpoint is not None
    assert not d.suspended


def test_telemetry_with_a_nan_timestamp_suspends_the_engine(drive: Drive) -> None:
    drive.force("search")
    drive.tick()
    d = drive.tick(drive.state(time_s=math.nan, x_m=-50.0))
    # Either suspended (the telemetry's age is unknown), or the boundary rule fires: the
    # engine must not fly a drone 50 m outside the field on as if all were well.
    assert d.setpoint is None or d.phase == "boundary"
